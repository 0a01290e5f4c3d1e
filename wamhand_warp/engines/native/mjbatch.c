/* Batched MuJoCo C stepping of the wamhand scene: every world on its own mjModel / mjData, in
 * parallel over a persistent pool of threads, one call per physics step for all worlds.
 *
 * Worlds with equal per-world parameters share one mjModel (read-only while stepping). Each
 * thread steps on one working mjData of its own: a world's state is copied in, stepped, copied
 * back (the large per-step arrays stay in the core's cache at any world count; the same results
 * bit for bit as stepping in the world's own data, wh_set_scratch).
 * Each world keeps its own mjData between calls (solver warm start included), so a world's
 * trajectory depends only on its own model and inputs: the same alone, at any place in any batch
 * and with any thread count, bit for bit.
 *
 * Per step and world (the pipeline Newton's SolverMuJoCo uses for its observables):
 *   inputs (float32 rows of the Warp arrays) -> qfrc_applied, xfrc_applied
 *   mj_forward -> mj_rnePostConstraint -> export contacts, wrist wrench, table force
 *   mj_implicit (implicit-fast Euler) -> mj_kinematics -> export joints and poses
 * and writes the engine seam (wamhand_warp/engines/signals.py) straight into the float32 Warp arrays whose
 * pointers the io struct holds. Nothing here is a Python object; the caller keeps the buffers alive.
 *
 * Built at install time as the package extension wamhand_warp.engines._mjbatch (setup.py, against the
 * headers and libmujoco of the pinned mujoco wheel); in a source tree without that build,
 * wamhand_warp/engines/mujoco_c.py compiles it at first use (cached by source hash). It is a plain C
 * library loaded with ctypes: no Python API.
 *
 * Failures are error codes, never hangs: wh_create returns NULL (and an errno) when an allocation
 * fails and keeps the threads it could start when pthread_create fails; wh_step returns a negative
 * code when no io is bound or the pool's threads do not finish within the step timeout (the batch is
 * then unusable). wh_io_layout exports sizeof / offsetof of the io struct so that the ctypes mirror
 * is checked field by field at load.
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stddef.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <mujoco/mujoco.h>

#if defined(__SSE__) || defined(__x86_64__)
#include <xmmintrin.h>
/* Floating-point control is per thread (the caller's may have flush-to-zero / denormals-are-zero
 * set by another library, the pool's threads do not): every world is stepped under the same
 * IEEE default control word, so its result does not depend on which thread stepped it. */
#define WH_FP_BEGIN unsigned int wh_csr_saved = _mm_getcsr(); _mm_setcsr(0x1F80);
#define WH_FP_END _mm_setcsr(wh_csr_saved);
#else
#define WH_FP_BEGIN
#define WH_FP_END
#endif

#define WH_MAX_THREADS 64
#define WH_PADS 4
#define WH_ABI 6

enum { WH_ERR_NOIO = -1, WH_ERR_TIMEOUT = -2, WH_ERR_BROKEN = -3 };

enum { ROLE_PAD_F1 = 0, ROLE_PAD_PALM = 3, ROLE_HAND = 4, ROLE_OBJECT = 5, ROLE_ENV = 6 };

typedef struct {
  /* layout of one world (identical in every world's model) */
  int arm_qpos[7], arm_dof[7];
  int hand_qpos[8], hand_dof[8];
  int obj_qpos, obj_dof;
  int palm_body, obj_body;
  int pad_body[WH_PADS];
  int body_count;
  const int* bodies;    /* (body_count,) MuJoCo body ids of the recorded bodies, -1: none */
  const int* geom_role; /* (ngeom,) ROLE_* or -1 */
  int max_contacts;

  /* inputs, rows of world_count */
  const float* tau;   /* (W, 15): arm 7, hand 8 [N m] */
  const float* push;  /* (W, 6): force, torque at the object COM, world [N, N m] */

  /* outputs (float32 unless said), rows of world_count */
  float* time;            /* (W,) */
  float* arm_q;           /* (W, 7) */
  float* arm_qd;          /* (W, 7) */
  float* hand_q;          /* (W, 8) */
  float* hand_qd;         /* (W, 8) */
  int32_t* contact_count; /* (W,) */
  int32_t* contact_pad;   /* (W, C) */
  float* contact_point;   /* (W, C, 3) */
  float* contact_normal;  /* (W, C, 3) */
  float* contact_force_n; /* (W, C) */
  float* contact_force_t; /* (W, C, 3) */
  float* pad_pose;        /* (W, 4, 7) p, q xyzw */
  float* wrist_wrench;    /* (W, 6) */
  float* sensor_pose;     /* (W, 7) */
  float* palm_pose;       /* (W, 7) */
  float* object_pose;     /* (W, 7) */
  float* object_twist;    /* (W, 6) */
  float* env_force;       /* (W,) */
  float* body_pose;       /* (W, B, 7), written by wh_export_bodies / wh_refresh */
  int32_t* status;        /* (W,) 0 ok, 1 diverged (frozen from then on) */
} wh_io;

enum { WH_PUSH = 1 };

typedef struct wh_batch wh_batch;
typedef struct {
  wh_batch* b;
  mjData* scratch; /* this thread's working data (NULL: step each world in its own data) */
} wh_thread;

struct wh_batch {
  int n;
  mjModel** m;
  mjData** d;
  int use_scratch; /* step on the threads' working data, the state copied in and out */
  wh_thread slot[WH_MAX_THREADS];
  const wh_io* io;
  int flags;
  /* pool */
  int nthread;
  pthread_t threads[WH_MAX_THREADS];
  pthread_mutex_t mu;
  pthread_cond_t start_cv, done_cv;
  long generation;
  int busy;
  int quit;
  int broken;       /* a step timed out: the pool's state is unknown, every later step fails */
  double timeout_s; /* longest wait for the pool in one step */
  atomic_int next;
};

/* Test hooks (tests/engines/test_native.py): 1 = pthread_create fails for every pool thread,
 * 2 = pool threads stall at the start of a step until the mode is cleared. */
static atomic_int wh_fault = 0;
void wh_test_fault(int mode) { atomic_store(&wh_fault, mode); }

static void pose7(float* out, const mjtNum* pos, const mjtNum* quat) {
  out[0] = (float)pos[0];
  out[1] = (float)pos[1];
  out[2] = (float)pos[2];
  out[3] = (float)quat[1];
  out[4] = (float)quat[2];
  out[5] = (float)quat[3];
  out[6] = (float)quat[0];
}

static int finite_state(const mjModel* m, const mjData* d) {
  for (int i = 0; i < m->nq; i++)
    if (!isfinite(d->qpos[i])) return 0;
  for (int i = 0; i < m->nv; i++)
    if (!isfinite(d->qvel[i]) || fabs(d->qvel[i]) > 1e4) return 0;
  return 1;
}

static void export_forces(const wh_io* io, int w, const mjModel* m, mjData* d) {
  /* wrist wrench: cfrc_int[palm] = [torque about subtree_com(root), force] of the parent on the hand */
  const mjtNum* cf = d->cfrc_int + 6 * io->palm_body;
  const mjtNum* c = d->subtree_com + 3 * m->body_rootid[io->palm_body];
  const mjtNum* s = d->xpos + 3 * io->palm_body;
  mjtNum r[3] = {c[0] - s[0], c[1] - s[1], c[2] - s[2]};
  mjtNum f[3] = {cf[3], cf[4], cf[5]};
  mjtNum ms[3] = {cf[0] + r[1] * f[2] - r[2] * f[1], cf[1] + r[2] * f[0] - r[0] * f[2],
                  cf[2] + r[0] * f[1] - r[1] * f[0]};
  float* ww = io->wrist_wrench + 6 * w;
  for (int k = 0; k < 3; k++) {
    ww[k] = (float)(-f[k]);
    ww[3 + k] = (float)(-ms[k]);
  }
  /* hand-object contacts into slots; table / floor on the object summed */
  const int cap = io->max_contacts;
  int32_t* pads = io->contact_pad + (size_t)cap * w;
  float* pts = io->contact_point + (size_t)3 * cap * w;
  float* nrm = io->contact_normal + (size_t)3 * cap * w;
  float* fn_out = io->contact_force_n + (size_t)cap * w;
  float* ft_out = io->contact_force_t + (size_t)3 * cap * w;
  for (int k = 0; k < cap; k++) pads[k] = -1;
  memset(pts, 0, sizeof(float) * 3 * cap);
  memset(nrm, 0, sizeof(float) * 3 * cap);
  memset(fn_out, 0, sizeof(float) * cap);
  memset(ft_out, 0, sizeof(float) * 3 * cap);
  int slot = 0;
  double env = 0.0;
  const int* role = io->geom_role;
  for (int i = 0; i < d->ncon; i++) {
    const mjContact* con = d->contact + i;
    int r1 = role[con->geom[0]], r2 = role[con->geom[1]];
    int hand1 = r1 >= 0 && r1 <= ROLE_HAND && r2 == ROLE_OBJECT;
    int hand2 = r2 >= 0 && r2 <= ROLE_HAND && r1 == ROLE_OBJECT;
    int env_pair = (r1 == ROLE_OBJECT && r2 == ROLE_ENV) || (r1 == ROLE_ENV && r2 == ROLE_OBJECT);
    if (!(hand1 || hand2 || env_pair)) continue;
    mjtNum force[6];
    mj_contactForce(m, d, i, force);
    const mjtNum* fr = con->frame; /* rows: normal, tangent 1, tangent 2 */
    mjtNum f2[3];                  /* force on geom 2, world */
    for (int j = 0; j < 3; j++) f2[j] = force[0] * fr[j] + force[1] * fr[3 + j] + force[2] * fr[6 + j];
    const mjtNum* n = fr;
    if (env_pair) {
      env += fabs(f2[0] * n[0] + f2[1] * n[1] + f2[2] * n[2]);
      continue;
    }
    mjtNum fo[3], no[3], p[3];
    int pad;
    if (hand1) {
      for (int j = 0; j < 3; j++) {
        fo[j] = f2[j];
        no[j] = n[j];
        p[j] = con->pos[j] - 0.5 * con->dist * n[j];
      }
      pad = r1;
    } else {
      for (int j = 0; j < 3; j++) {
        fo[j] = -f2[j];
        no[j] = -n[j];
        p[j] = con->pos[j] + 0.5 * con->dist * n[j];
      }
      pad = r2;
    }
    mjtNum fnv = fo[0] * no[0] + fo[1] * no[1] + fo[2] * no[2];
    if (fnv <= 0.0 || slot >= cap) continue;
    pads[slot] = pad == ROLE_HAND ? -1 : pad;
    for (int j = 0; j < 3; j++) {
      pts[3 * slot + j] = (float)p[j];
      nrm[3 * slot + j] = (float)no[j];
      ft_out[3 * slot + j] = (float)(fo[j] - fnv * no[j]);
    }
    fn_out[slot] = (float)fnv;
    slot++;
  }
  io->contact_count[w] = slot;
  io->env_force[w] = (float)env;
}

/* Poses of the recorded bodies of world w (identity for a body the model lacks). */
static void export_bodies(const wh_io* io, int w, const mjData* d) {
  if (!io->body_pose) return;
  float* out = io->body_pose + (size_t)7 * io->body_count * w;
  for (int k = 0; k < io->body_count; k++) {
    int b = io->bodies[k];
    if (b < 0) {
      memset(out + 7 * k, 0, 7 * sizeof(float));
      out[7 * k + 6] = 1.0f;
    } else {
      pose7(out + 7 * k, d->xpos + 3 * b, d->xquat + 4 * b);
    }
  }
}

static void export_state(const wh_io* io, int w, const mjModel* m, const mjData* d) {
  (void)m;
  io->time[w] = (float)d->time;
  for (int k = 0; k < 7; k++) {
    io->arm_q[7 * w + k] = (float)d->qpos[io->arm_qpos[k]];
    io->arm_qd[7 * w + k] = (float)d->qvel[io->arm_dof[k]];
  }
  for (int k = 0; k < 8; k++) {
    io->hand_q[8 * w + k] = (float)d->qpos[io->hand_qpos[k]];
    io->hand_qd[8 * w + k] = (float)d->qvel[io->hand_dof[k]];
  }
  for (int k = 0; k < WH_PADS; k++) {
    int b = io->pad_body[k];
    pose7(io->pad_pose + (size_t)7 * (WH_PADS * w + k), d->xpos + 3 * b, d->xquat + 4 * b);
  }
  int pb = io->palm_body, ob = io->obj_body;
  pose7(io->palm_pose + 7 * w, d->xpos + 3 * pb, d->xquat + 4 * pb);
  memcpy(io->sensor_pose + 7 * w, io->palm_pose + 7 * w, 7 * sizeof(float));
  pose7(io->object_pose + 7 * w, d->xpos + 3 * ob, d->xquat + 4 * ob);
  /* free joint qvel: linear velocity of the body origin (world), angular velocity (body frame) */
  const mjtNum* v = d->qvel + io->obj_dof;
  const mjtNum* R = d->xmat + 9 * ob;
  float* tw = io->object_twist + 6 * w;
  for (int k = 0; k < 3; k++) {
    tw[k] = (float)v[k];
    tw[3 + k] = (float)(R[3 * k] * v[3] + R[3 * k + 1] * v[4] + R[3 * k + 2] * v[5]);
  }
}

static void mark_diverged(const wh_io* io, int w) {
  io->status[w] = 1;
  for (int k = 0; k < 7; k++) io->object_pose[7 * w + k] = NAN;
}

/* The state a step reads (mjSTATE_INTEGRATION of this scene: no actuators, mocap or user data)
 * from world data src into working data dst; copy_out adds what is read after a step (qacc, the
 * bodies' poses, the applied forces). */
static void copy_state(const mjModel* m, mjData* dst, const mjData* src, int copy_out) {
  dst->time = src->time;
  memcpy(dst->qpos, src->qpos, sizeof(mjtNum) * m->nq);
  memcpy(dst->qvel, src->qvel, sizeof(mjtNum) * m->nv);
  memcpy(dst->qacc_warmstart, src->qacc_warmstart, sizeof(mjtNum) * m->nv);
  if (m->na) memcpy(dst->act, src->act, sizeof(mjtNum) * m->na);
  if (m->nu) memcpy(dst->ctrl, src->ctrl, sizeof(mjtNum) * m->nu);
  if (m->neq) memcpy(dst->eq_active, src->eq_active, sizeof(mjtByte) * m->neq);
  if (m->nmocap) {
    memcpy(dst->mocap_pos, src->mocap_pos, sizeof(mjtNum) * 3 * m->nmocap);
    memcpy(dst->mocap_quat, src->mocap_quat, sizeof(mjtNum) * 4 * m->nmocap);
  }
  if (m->nuserdata) memcpy(dst->userdata, src->userdata, sizeof(mjtNum) * m->nuserdata);
  memcpy(dst->qfrc_applied, src->qfrc_applied, sizeof(mjtNum) * m->nv);
  memcpy(dst->xfrc_applied, src->xfrc_applied, sizeof(mjtNum) * 6 * m->nbody);
  if (copy_out) {
    memcpy(dst->qacc, src->qacc, sizeof(mjtNum) * m->nv);
    memcpy(dst->xpos, src->xpos, sizeof(mjtNum) * 3 * m->nbody);
    memcpy(dst->xquat, src->xquat, sizeof(mjtNum) * 4 * m->nbody);
    memcpy(dst->xmat, src->xmat, sizeof(mjtNum) * 9 * m->nbody);
  }
}

static void step_world(wh_batch* b, int w, mjData* scratch) {
  const wh_io* io = b->io;
  if (io->status[w] != 0) return; /* a diverged world is frozen; the others go on */
  const mjModel* m = b->m[w];
  mjData* own = b->d[w];
  /* with working data: the world's state in, the step on this thread's data (its large arrays stay
   * in this core's cache whatever the world count), the state out */
  mjData* d = scratch ? scratch : own;
  if (scratch) copy_state(m, d, own, 0);
  const float* tau = io->tau + 15 * w;
  for (int k = 0; k < 7; k++) d->qfrc_applied[io->arm_dof[k]] = tau[k];
  for (int k = 0; k < 8; k++) d->qfrc_applied[io->hand_dof[k]] = tau[7 + k];
  mjtNum* xf = d->xfrc_applied + 6 * io->obj_body;
  if (b->flags & WH_PUSH) {
    for (int k = 0; k < 6; k++) xf[k] = io->push[6 * w + k];
  } else {
    for (int k = 0; k < 6; k++) xf[k] = 0.0;
  }
  mj_forward(m, d);
  mj_rnePostConstraint(m, d);
  export_forces(io, w, m, d);
  mj_implicit(m, d);
  mj_kinematics(m, d);
  if (scratch) copy_state(m, own, d, 1);
  if (!finite_state(m, d)) {
    mark_diverged(io, w);
    return;
  }
  export_state(io, w, m, d);
}

static void run_share(wh_batch* b, int t) {
  int w;
  mjData* scratch = b->use_scratch ? b->slot[t].scratch : NULL;
  WH_FP_BEGIN
  while ((w = atomic_fetch_add(&b->next, 1)) < b->n) step_world(b, w, scratch);
  WH_FP_END
}

static void* worker(void* arg) {
  wh_thread* self = (wh_thread*)arg;
  wh_batch* b = self->b;
  int t = (int)(self - b->slot);
  long seen = 0;
  for (;;) {
    pthread_mutex_lock(&b->mu);
    while (!b->quit && b->generation == seen) pthread_cond_wait(&b->start_cv, &b->mu);
    if (b->quit) {
      pthread_mutex_unlock(&b->mu);
      return NULL;
    }
    seen = b->generation;
    pthread_mutex_unlock(&b->mu);
    while (atomic_load(&wh_fault) == 2) {
      struct timespec ts = {0, 5000000};
      nanosleep(&ts, NULL);
    }
    run_share(b, t);
    pthread_mutex_lock(&b->mu);
    if (--b->busy == 0) pthread_cond_signal(&b->done_cv);
    pthread_mutex_unlock(&b->mu);
  }
}

int wh_abi(void) { return WH_ABI; }

/* mjVERSION_HEADER of the headers this library was compiled with (mujoco.mj_version() must equal it). */
int wh_mujoco_header_version(void) { return mjVERSION_HEADER; }

/* sizeof(wh_io) then the offset of every field, in declaration order; returns how many were
 * written (at most cap). The ctypes mirror in mujoco_c.py is compared with this at load. */
#define WH_IO_FIELDS(X)                                                                              \
  X(arm_qpos) X(arm_dof) X(hand_qpos) X(hand_dof) X(obj_qpos) X(obj_dof) X(palm_body) X(obj_body)    \
  X(pad_body) X(body_count) X(bodies) X(geom_role) X(max_contacts) X(tau) X(push) X(time) X(arm_q)   \
  X(arm_qd) X(hand_q) X(hand_qd) X(contact_count) X(contact_pad) X(contact_point) X(contact_normal)  \
  X(contact_force_n) X(contact_force_t) X(pad_pose) X(wrist_wrench) X(sensor_pose) X(palm_pose)      \
  X(object_pose) X(object_twist) X(env_force) X(body_pose) X(status)
int wh_io_layout(long long* out, int cap) {
  long long all[64];
  int k = 0;
  all[k++] = (long long)sizeof(wh_io);
#define WH_OFF(f) all[k++] = (long long)offsetof(wh_io, f);
  WH_IO_FIELDS(WH_OFF)
#undef WH_OFF
  int n = k < cap ? k : cap;
  for (int i = 0; i < n; i++) out[i] = all[i];
  return n;
}

static void free_batch(wh_batch* b) {
  for (int t = 0; t < WH_MAX_THREADS; t++)
    if (b->slot[t].scratch) mj_deleteData(b->slot[t].scratch);
  free(b->m);
  free(b->d);
  free(b);
}

/* A batch of n worlds stepped by nthread threads (the caller's included). Returns NULL with *err an
 * errno when memory or the pool's locks cannot be had; when pthread_create fails the pool keeps the
 * threads that started (wh_thread_count) and *err is that failure's code (0 otherwise). */
wh_batch* wh_create(int n, mjModel** models, mjData** datas, int nthread, int* err) {
  int dummy;
  if (!err) err = &dummy;
  *err = 0;
  if (n < 1 || !models || !datas) {
    *err = EINVAL;
    return NULL;
  }
  wh_batch* b = (wh_batch*)calloc(1, sizeof(wh_batch));
  if (!b) {
    *err = ENOMEM;
    return NULL;
  }
  b->n = n;
  b->timeout_s = 300.0;
  b->m = (mjModel**)malloc(sizeof(mjModel*) * (size_t)n);
  b->d = (mjData**)malloc(sizeof(mjData*) * (size_t)n);
  if (!b->m || !b->d) {
    free_batch(b);
    *err = ENOMEM;
    return NULL;
  }
  memcpy(b->m, models, sizeof(mjModel*) * (size_t)n);
  memcpy(b->d, datas, sizeof(mjData*) * (size_t)n);
  if (nthread > n) nthread = n;
  if (nthread > WH_MAX_THREADS) nthread = WH_MAX_THREADS;
  if (nthread < 1) nthread = 1;
  int rc = pthread_mutex_init(&b->mu, NULL);
  if (rc == 0 && (rc = pthread_cond_init(&b->start_cv, NULL)) != 0) pthread_mutex_destroy(&b->mu);
  if (rc == 0 && (rc = pthread_cond_init(&b->done_cv, NULL)) != 0) {
    pthread_cond_destroy(&b->start_cv);
    pthread_mutex_destroy(&b->mu);
  }
  if (rc != 0) {
    free_batch(b);
    *err = rc;
    return NULL;
  }
  /* one working data per thread (all worlds' models have the same sizes); none: each world steps
   * in its own data */
  b->use_scratch = 1;
  for (int t = 0; t < nthread; t++) {
    b->slot[t].b = b;
    b->slot[t].scratch = mj_makeData(models[0]);
    if (!b->slot[t].scratch) b->use_scratch = 0;
  }
  /* the calling thread is worker 0 */
  b->nthread = 1;
  for (int t = 1; t < nthread; t++) {
    rc = atomic_load(&wh_fault) == 1 ? EAGAIN : pthread_create(&b->threads[t], NULL, worker, &b->slot[t]);
    if (rc != 0) {
      *err = rc;
      break;
    }
    b->nthread = t + 1;
  }
  return b;
}

int wh_thread_count(const wh_batch* b) { return b ? b->nthread : 0; }

/* Longest wait for the pool in one wh_step [s] (> 0). */
void wh_set_timeout(wh_batch* b, double seconds) {
  if (b && seconds > 0.0) b->timeout_s = seconds;
}

void wh_set_io(wh_batch* b, const wh_io* io) { b->io = io; }

/* 1: step on the threads' working data (the default), 0: each world in its own data; the same
 * results bit for bit (tests/engines/test_world_models.py). Returns the mode in effect. */
int wh_set_scratch(wh_batch* b, int on) {
  if (!b) return 0;
  int all = 1;
  for (int t = 0; t < b->nthread; t++) all = all && b->slot[t].scratch != NULL;
  b->use_scratch = on && all;
  return b->use_scratch;
}

/* The model each world steps from now on (n pointers; worlds may share one: a model is read-only
 * while stepping). Call between steps only. */
void wh_set_models(wh_batch* b, mjModel** models) {
  if (b && models) memcpy(b->m, models, sizeof(mjModel*) * (size_t)b->n);
}

static struct timespec deadline_after(double seconds) {
  struct timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  double whole = floor(seconds);
  ts.tv_sec += (time_t)whole;
  ts.tv_nsec += (long)((seconds - whole) * 1e9);
  if (ts.tv_nsec >= 1000000000L) {
    ts.tv_sec += 1;
    ts.tv_nsec -= 1000000000L;
  }
  return ts;
}

/* Step every world once. Returns the number of worlds flagged diverged, or WH_ERR_NOIO (no io
 * bound), WH_ERR_TIMEOUT (the pool did not finish within the timeout: the batch is broken from then
 * on), WH_ERR_BROKEN (a step of this batch timed out before). */
int wh_step(wh_batch* b, int flags) {
  if (!b || !b->io) return WH_ERR_NOIO;
  if (b->broken) return WH_ERR_BROKEN;
  b->flags = flags;
  atomic_store(&b->next, 0);
  if (b->nthread > 1) {
    pthread_mutex_lock(&b->mu);
    b->busy = b->nthread - 1;
    b->generation++;
    pthread_cond_broadcast(&b->start_cv);
    pthread_mutex_unlock(&b->mu);
    run_share(b, 0);
    struct timespec until = deadline_after(b->timeout_s);
    pthread_mutex_lock(&b->mu);
    int rc = 0;
    while (b->busy > 0 && rc != ETIMEDOUT) rc = pthread_cond_timedwait(&b->done_cv, &b->mu, &until);
    int late = b->busy > 0;
    if (late) b->broken = 1;
    pthread_mutex_unlock(&b->mu);
    if (late) return WH_ERR_TIMEOUT;
  } else {
    run_share(b, 0);
  }
  int bad = 0;
  for (int w = 0; w < b->n; w++) bad += b->io->status[w] != 0;
  return bad;
}

/* Forward kinematics and export of every world without stepping (after a reset). */
void wh_refresh(wh_batch* b) {
  const wh_io* io = b->io;
  if (!io || b->broken) return;
  WH_FP_BEGIN
  for (int w = 0; w < b->n; w++) {
    mj_forward(b->m[w], b->d[w]);
    mj_rnePostConstraint(b->m[w], b->d[w]);
    export_forces(io, w, b->m[w], b->d[w]);
    export_state(io, w, b->m[w], b->d[w]);
    export_bodies(io, w, b->d[w]);
  }
  WH_FP_END
}

/* Body poses of every world from the current kinematics (for recording). */
void wh_export_bodies(wh_batch* b) {
  if (!b->io || b->broken) return;
  for (int w = 0; w < b->n; w++) export_bodies(b->io, w, b->d[w]);
}

void wh_destroy(wh_batch* b) {
  if (!b) return;
  pthread_mutex_lock(&b->mu);
  b->quit = 1;
  pthread_cond_broadcast(&b->start_cv);
  /* a broken batch: give the late threads one more timeout to finish; if they do not, leave them
   * (detached) with the batch's memory rather than wait forever */
  int rc = 0;
  if (b->broken) {
    struct timespec until = deadline_after(b->timeout_s);
    while (b->busy > 0 && rc != ETIMEDOUT) rc = pthread_cond_timedwait(&b->done_cv, &b->mu, &until);
  }
  int stuck = b->busy > 0 && b->broken;
  pthread_mutex_unlock(&b->mu);
  if (stuck) {
    for (int t = 1; t < b->nthread; t++) pthread_detach(b->threads[t]);
    return;
  }
  for (int t = 1; t < b->nthread; t++) pthread_join(b->threads[t], NULL);
  pthread_mutex_destroy(&b->mu);
  pthread_cond_destroy(&b->start_cv);
  pthread_cond_destroy(&b->done_cv);
  free_batch(b);
}

/* Copy n (pointer, size) pieces back to back into dst: one record row of a recorder. */
void wh_gather(int n, void* const* src, const size_t* nbytes, void* dst) {
  char* o = (char*)dst;
  for (int i = 0; i < n; i++) {
    memcpy(o, src[i], nbytes[i]);
    o += nbytes[i];
  }
}
