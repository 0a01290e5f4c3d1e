"""Launch overhead out of the hot path: record a stage's launches once as a graph, replay it.

``wp.launch`` packs every argument in Python (~13 us for a small kernel on this CPU, ~20 us for
the controller's 30-argument kernels). A stage whose arrays are bound once runs its eager step a
first time inside :class:`capturing`, which records the launches as a Warp graph
(``wp.ScopedCapture``: a CUDA graph on CUDA, Warp's APIC operation stream on the CPU), and then
replays the graph with ``wp.capture_launch`` (~1.3 us for five launches on the CPU). The same code
path captures CUDA graphs on a GPU.

Blocks launch with plain ``wp.launch``; the capture records whatever they launch. Rules for a
captured step: launches only (no host reads or writes, no allocation), every scalar a
constant; a value that changes between replays lives in a device array.
"""

from __future__ import annotations

import warp as wp


class Replay:
    """A captured sequence of launches; calling it replays them."""

    __slots__ = ("graph",)

    def __init__(self) -> None:
        self.graph = None

    def __call__(self) -> None:
        wp.capture_launch(self.graph)


class capturing:
    """``with capturing(device) as replay: block.step(...)`` records the step's launches into
    ``replay`` (not executed while recording); on exit the graph runs once (``run=True``), so the
    step has happened exactly once. Later ``replay()`` calls repeat it."""

    def __init__(self, device, *, run: bool = True) -> None:
        self.device = wp.get_device(device)
        self.run = run
        self.replay = Replay()
        self._cap = None

    def __enter__(self) -> Replay:
        self._cap = wp.ScopedCapture(device=self.device)
        self._cap.__enter__()
        return self.replay

    def __exit__(self, exc_type, exc, tb) -> None:
        self._cap.__exit__(exc_type, exc, tb)
        if exc_type is None:
            self.replay.graph = self._cap.graph
            if self.run:
                self.replay()


class Recorded:
    """One kernel bound to fixed arrays (``inputs`` then ``outputs``), captured as a graph (not run
    at construction); calling it replays the launch."""

    __slots__ = ("_replay",)

    def __init__(self, kernel, dim, inputs: list, outputs: list | None = None, device=None):
        with capturing(device, run=False) as replay:
            wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs or [], device=wp.get_device(device))
        self._replay = replay

    def __call__(self) -> None:
        wp.capture_launch(self._replay.graph)
