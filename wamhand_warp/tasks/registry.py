"""The tasks by name: one line per task (``"name": "module"``, the module defining ``TASK``).

Adding a task: a folder ``wamhand_warp/tasks/<name>/`` with ``task.py`` (``TASK = Task(...)``, see
:mod:`wamhand_warp.tasks.descriptor`) and its line in :data:`TASKS`. ``wamhand tasks`` lists them,
``--task NAME`` picks one on ``run``, ``sweep`` and ``config show``.
"""

from __future__ import annotations

import importlib

from wamhand_warp.tasks.descriptor import Task

#: name -> module that defines ``TASK`` (imported on first use; the first is the default task).
TASKS: dict[str, str] = {
    "case_study": "wamhand_warp.tasks.case_study.task",
    "breakaway": "wamhand_warp.tasks.breakaway.task",
}
DEFAULT_TASK = next(iter(TASKS))


def task_names() -> tuple[str, ...]:
    return tuple(TASKS)


def get_task(name: str | None = None) -> Task:
    """The descriptor of task ``name`` (default :data:`DEFAULT_TASK`); ``ValueError`` naming the known
    tasks for another name."""
    name = DEFAULT_TASK if name is None else name
    if name not in TASKS:
        raise ValueError(f"task: expected one of {', '.join(TASKS)}, got {name!r}")
    task = importlib.import_module(TASKS[name]).TASK
    if task.name != name:
        raise ValueError(f"task: {TASKS[name]} declares the task {task.name!r}, registered as {name!r}")
    return task


def use_task(name: str | None = None) -> Task:
    """:func:`get_task`, and make its sweep parameters (its short names and every key of its config,
    per world or per build by its rule) the ones :mod:`wamhand_warp.sweep` resolves names through."""
    from wamhand_warp.sweep import keys

    task = get_task(name)
    active = keys._ACTIVE[0] if keys._ACTIVE else None
    if active is None or active.task != task.name:
        keys.use(keys.ParamCatalogue(task=task.name, config_cls=task.config, aliases=task.sweep_params(),
                                     world_param=task.world_param))  # fmt: skip
    return task


def task_of_config(cfg) -> Task:
    """The task whose config class ``cfg`` is an instance of."""
    for name in TASKS:
        task = get_task(name)
        if isinstance(cfg, task.config()):
            return task
    raise ValueError(f"task: {type(cfg).__name__} is the config of no registered task ({', '.join(TASKS)})")


__all__ = ["DEFAULT_TASK", "TASKS", "get_task", "task_names", "task_of_config", "use_task"]
