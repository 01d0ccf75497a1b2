/* The whole-robot coupling substep in C: the same steps, in the same order and with the
 * same arithmetic, as WholeRobotPlant.substep in whole_robot.py (the reference; a test
 * holds the two together). Appended by whole_robot.py to the CasADi-generated transmission
 * functions (hamr_plant_tick_ext_batch, hamr_leg_pose_batch) and linked against the
 * libmujoco of the installed mujoco wheel. */
#include <math.h>
#include <time.h>
#include <mujoco/mujoco.h>

/* NL comes from hamrgen/robot/shape.py (N_LEGS), the record's columns REC_* from
   WholeRobotPlant.RECORD_LAYOUT: whole_robot.py prepends their #defines. */
#if !defined(NL) || !defined(REC_QPOS)
#error "compile through hamrgen.plant.whole_robot"
#endif
#define NPOSE 10

typedef struct {
  int floating;
  int chassis;
  int leg_body[NL];
  int tip_site[NL];
  int qadr[NL][2];      /* (swing, lift) */
  int dadr[NL][2];
  double armature[NL][2];
  double side[NL];
  double hip[NL][3];
  double floor_n[3];
  double radius;
  double h;
  int ext0;             /* column of ext_pen_m (the floor block, params.py "ext_*") */
  int n_params;
  int n_states;         /* row width of the state buffers: states and quadratures */
  int clock;            /* column of the substep clock; the impulse (3) follows it */
} hamr_whole_cfg;

typedef struct {
  double pose[NL][NPOSE];
  double alpha[NL][2];
  double force_world[NL][3];   /* mean floor force on each foot over the last substep */
  double force_hip[NL][3];
  double normal_hip[NL][3];
  double arm_world[NL][3];     /* contact point - chassis origin, world, at t_k */
  double rot[9];               /* chassis rotation at t_k, row-major */
  double qvel_prev[6];         /* the chassis' velocity at the last substep's start */
  double floor_work_body_J;    /* the floor's work on the body as mj_step applied it */
  double pen[NL];
  int in_contact[NL];
  int cur;
  int timing;           /* 1: accumulate the thread CPU times below (profiling) */
  double t_mujoco_s;    /* in mj_step */
  double t_trans_s;     /* in the floor's inputs, the transmissions' RK4 substep, leg pose */
} hamr_whole_state;

static double hamr_now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int hamr_plant_tick_ext_batch(int n, const double *x, const double *u, const double *p,
                              double *out);
int hamr_leg_pose_batch(int n, const double *x, const double *p, double *out);

static void sync_legs(const hamr_whole_cfg *c, mjData *d, const hamr_whole_state *s) {
  int i;
  for (i = 0; i < NL; ++i) {
    d->qpos[c->qadr[i][0]] = s->pose[i][0];
    d->qpos[c->qadr[i][1]] = s->pose[i][1];
    d->qvel[c->dadr[i][0]] = s->pose[i][2];
    d->qvel[c->dadr[i][1]] = s->pose[i][3];
  }
}

/* The floor's law inputs of each transmission at t_k (WholeRobotPlant._floor_inputs). */
static void floor_inputs(const hamr_whole_cfg *c, const mjData *d, hamr_whole_state *s,
                         double *p) {
  const double *pos, *n = c->floor_n;
  double *rot = s->rot, vp[6] = {0, 0, 0, 0, 0, 0};
  int i, j;
  if (c->floating) {
    pos = d->qpos;
    mju_quat2Mat(rot, d->qpos + 3);
    for (j = 0; j < 6; ++j) {
      vp[j] = 2.0 * d->qvel[j] - s->qvel_prev[j];
      s->qvel_prev[j] = d->qvel[j];
    }
  } else {
    pos = d->xpos + 3 * c->chassis;
    for (j = 0; j < 9; ++j) rot[j] = d->xmat[9 * c->chassis + j];
  }
  for (i = 0; i < NL; ++i) {
    double tb[3], tw[3], mir[3], *pr = p + i * c->n_params + c->ext0;
    mir[0] = 1.0; mir[1] = c->side[i]; mir[2] = 1.0;
    for (j = 0; j < 3; ++j) tb[j] = s->pose[i][4 + j] * mir[j] + c->hip[i][j];
    for (j = 0; j < 3; ++j) tw[j] = rot[3 * j] * tb[0] + rot[3 * j + 1] * tb[1] + rot[3 * j + 2] * tb[2];
    s->pen[i] = c->radius - ((pos[0] + tw[0]) * n[0] + (pos[1] + tw[1]) * n[1]
                             + (pos[2] + tw[2]) * n[2]);
    for (j = 0; j < 3; ++j) s->arm_world[i][j] = tw[j] - c->radius * n[j];
    for (j = 0; j < 3; ++j)
      s->normal_hip[i][j] = (rot[j] * n[0] + rot[3 + j] * n[1] + rot[6 + j] * n[2]) * mir[j];
    pr[0] = s->pen[i];
    for (j = 0; j < 6; ++j) pr[1 + j] = s->pose[i][4 + j];
    if (c->floating) {
      double cr[3];
      cr[0] = vp[4] * tb[2] - vp[5] * tb[1];
      cr[1] = vp[5] * tb[0] - vp[3] * tb[2];
      cr[2] = vp[3] * tb[1] - vp[4] * tb[0];
      for (j = 0; j < 3; ++j)
        pr[7 + j] = (rot[j] * vp[0] + rot[3 + j] * vp[1] + rot[6 + j] * vp[2] + cr[j]) * mir[j];
    } else {
      for (j = 0; j < 3; ++j) pr[7 + j] = 0.0;
    }
    for (j = 0; j < 3; ++j) pr[10 + j] = s->normal_hip[i][j];
  }
}

/* n_sub substeps with the amplifier commands v (NL x 2) held; x0, x1 the two state
 * buffers (NL x n_states), s->cur the current one. Returns 0, or 1 if a native call failed. */
int hamr_whole_substeps(const mjModel *m, mjData *d, const hamr_whole_cfg *c,
                        hamr_whole_state *s, double *x0, double *x1, const double *v,
                        double *p, int n_sub) {
  int k, i, j;
  for (k = 0; k < n_sub; ++k) {
    double *xs[2], *x, rates[NL][2], fsum[3] = {0, 0, 0}, tsum[3] = {0, 0, 0};
    const double *rot = s->rot;
    double t0 = s->timing ? hamr_now_s() : 0.0, t1;
    xs[0] = x0;
    xs[1] = x1;
    /* 1. the floor under each foot at t_k; the transmissions integrate its law */
    floor_inputs(c, d, s, p);
    x = xs[s->cur];
    for (i = 0; i < NL; ++i)
      for (j = 0; j < 4; ++j) x[i * c->n_states + c->clock + j] = 0.0;
    if (hamr_plant_tick_ext_batch(NL, xs[s->cur], v, p, xs[1 - s->cur])) return 1;
    s->cur = 1 - s->cur;
    x = xs[s->cur];
    for (i = 0; i < NL; ++i) { rates[i][0] = s->pose[i][2]; rates[i][1] = s->pose[i][3]; }
    if (hamr_leg_pose_batch(NL, x, p, &s->pose[0][0])) return 1;
    for (i = 0; i < NL; ++i)
      for (j = 0; j < 2; ++j) s->alpha[i][j] = (s->pose[i][2 + j] - rates[i][j]) * (1.0 / c->h);
    /* 2. the chassis receives the mean force each foot received, at its contact point */
    for (i = 0; i < NL; ++i) {
      double fb[3], mir[3], fn = 0.0;
      const double *r = s->arm_world[i];
      double *fw = s->force_world[i];
      mir[0] = 1.0; mir[1] = c->side[i]; mir[2] = 1.0;
      for (j = 0; j < 3; ++j) {
        s->force_hip[i][j] = x[i * c->n_states + c->clock + 1 + j] * (1.0 / c->h);
        fb[j] = s->force_hip[i][j] * mir[j];
        fn += s->force_hip[i][j] * s->normal_hip[i][j];
      }
      s->in_contact[i] = fn > 0.0;
      for (j = 0; j < 3; ++j) fw[j] = rot[3 * j] * fb[0] + rot[3 * j + 1] * fb[1] + rot[3 * j + 2] * fb[2];
      for (j = 0; j < 3; ++j) fsum[j] += fw[j];
      tsum[0] += r[1] * fw[2] - r[2] * fw[1];
      tsum[1] += r[2] * fw[0] - r[0] * fw[2];
      tsum[2] += r[0] * fw[1] - r[1] * fw[0];
    }
    for (i = 0; i < NL; ++i)
      for (j = 0; j < 2; ++j) d->qfrc_applied[c->dadr[i][j]] = c->armature[i][j] * s->alpha[i][j];
    if (c->floating)
      for (j = 0; j < 3; ++j) {
        d->qfrc_applied[j] = fsum[j];
        d->qfrc_applied[3 + j] = rot[j] * tsum[0] + rot[3 + j] * tsum[1] + rot[6 + j] * tsum[2];
      }
    if (s->timing) { t1 = hamr_now_s(); s->t_trans_s += t1 - t0; t0 = t1; }
    mj_step(m, d);
    if (s->timing) s->t_mujoco_s += hamr_now_s() - t0;
    if (c->floating) {   /* the floor's work on the body over the step, h v_{k+1} */
      double w = 0.0;
      for (j = 0; j < 6; ++j) w += d->qfrc_applied[j] * d->qvel[j];
      s->floor_work_body_J += w * c->h;
    }
    sync_legs(c, d, s);
  }
  return 0;
}

/* ---- one tick and its records, for a native closed loop (hamrgen/whole/lockstep.c) ----
 * A native loop calls these through function pointers with an opaque context, so that the
 * SIL layer needs neither MuJoCo's headers nor this file's structs. */
int hamr_plant_outputs_batch(int n, const double *x, const double *p, double *out);

#define HAMR_WHOLE_NOUT 14   /* rows of hamr_plant_outputs (transmission.OUTPUT_LAYOUT) */

typedef struct {
  const mjModel *m;
  mjData *d;
  const hamr_whole_cfg *c;
  hamr_whole_state *s;
  double *x0, *x1;      /* the two state buffers (NL x n_states), s->cur the current one */
  double *v;            /* amplifier commands (NL x 2), written by hamr_whole_tick */
  double *p;            /* parameters (NL x n_params) */
  int n_sub;            /* substeps per tick */
  int chassis_geom;
  int col_q[2], col_qd[2], col_vm[2], col_v[2];   /* state columns (swing, lift) */
  int out_im, out_legxz;                          /* rows of the outputs */
  double fail_value;    /* detail of the last failure (penetration, m) */
} hamr_whole_ctx;

/* One tick: hold the commands u (2 NL, channel order = leg-major (swing, lift)) over n_sub
 * substeps, then the checks of WholeRobotPlant._check. Returns 0; 1 if a native
 * evaluation failed; 2 NaN/Inf in the state; 3 the chassis more than 1 mm into the floor
 * (fail_value: its depth, m). */
int hamr_whole_tick(void *vctx, const double *u) {
  hamr_whole_ctx *t = (hamr_whole_ctx *)vctx;
  const mjModel *m = t->m;
  mjData *d = t->d;
  const double *x;
  int i, n;
  for (i = 0; i < 2 * NL; ++i) t->v[i] = u[i];
  if (hamr_whole_substeps(m, d, t->c, t->s, t->x0, t->x1, t->v, t->p, t->n_sub)) return 1;
  x = t->s->cur ? t->x1 : t->x0;
  for (i = 0; i < m->nq; ++i) if (!isfinite(d->qpos[i])) return 2;
  for (i = 0; i < m->nv; ++i) if (!isfinite(d->qvel[i])) return 2;
  for (i = 0; i < NL * t->c->n_states; ++i) if (!isfinite(x[i])) return 2;
  n = d->ncon;
  if (n > 0) {   /* the feet's floor is the transmissions': a contact is the chassis' */
    double low = 0.0;
    for (i = 0; i < n; ++i) {
      const mjContact *ct = d->contact + i;
      if ((ct->geom[0] == t->chassis_geom || ct->geom[1] == t->chassis_geom) && ct->dist < -1e-3
          && ct->dist < low)
        low = ct->dist;
    }
    if (low < 0.0) { t->fail_value = -low; return 3; }
  }
  return 0;
}

/* The record of the current state (layout: WholeRobotPlant.RECORD_LAYOUT, whose columns
 * whole_robot.py prepends as the REC_* macros): q, qdot, V^m, V, i^m (2 NL each), leg-tip
 * l^x l^z (NL x 2), body position (3), quaternion (4), velocity (3), angular velocity (3),
 * feet (NL x 3) and their velocities (NL x 3, world), contact forces (NL x 3, world), in
 * contact (NL, 0/1), qpos (nq). Recomputes MuJoCo's kinematics
 * and body velocities at the current state (derived quantities only: the next mj_step
 * recomputes them), so that the feet are those of this instant. Returns 0, 1 on failure. */
int hamr_whole_record(void *vctx, double *r) {
  hamr_whole_ctx *t = (hamr_whole_ctx *)vctx;
  const mjModel *m = t->m;
  mjData *d = t->d;
  const hamr_whole_cfg *c = t->c;
  const hamr_whole_state *s = t->s;
  const double *x = s->cur ? t->x1 : t->x0;
  double y[NL * HAMR_WHOLE_NOUT], vel[6];
  int i, j, ns = c->n_states;
  if (hamr_plant_outputs_batch(NL, x, t->p, y)) return 1;
  for (i = 0; i < NL; ++i)
    for (j = 0; j < 2; ++j) {
      const double *xi = x + i * ns;
      r[REC_Q_M + 2 * i + j] = xi[t->col_q[j]];
      r[REC_QDOT_M_PER_S + 2 * i + j] = xi[t->col_qd[j]];
      r[REC_VM_V + 2 * i + j] = xi[t->col_vm[j]];
      r[REC_V_V + 2 * i + j] = xi[t->col_v[j]];
      r[REC_I_M_A + 2 * i + j] = y[i * HAMR_WHOLE_NOUT + t->out_im + j];
      r[REC_LEG_XZ_M + 2 * i + j] = y[i * HAMR_WHOLE_NOUT + t->out_legxz + j];
    }
  mj_kinematics(m, d);
  mj_comPos(m, d);
  mj_comVel(m, d);
  if (c->floating) {
    for (j = 0; j < 3; ++j) r[REC_BODY_POS_M + j] = d->qpos[j];
    for (j = 0; j < 4; ++j) r[REC_BODY_QUAT + j] = d->qpos[3 + j];
    for (j = 0; j < 6; ++j) r[REC_BODY_VEL_M_PER_S + j] = d->qvel[j];   /* and the angular */
  } else {
    for (j = 0; j < 3; ++j) r[REC_BODY_POS_M + j] = d->xpos[3 * c->chassis + j];
    for (j = 0; j < 4; ++j) r[REC_BODY_QUAT + j] = d->xquat[4 * c->chassis + j];
    for (j = 0; j < 6; ++j) r[REC_BODY_VEL_M_PER_S + j] = 0.0;
  }
  for (i = 0; i < NL; ++i) {
    mj_objectVelocity(m, d, mjOBJ_SITE, c->tip_site[i], vel, 0);
    for (j = 0; j < 3; ++j) {
      r[REC_FEET_WORLD_M + 3 * i + j] = d->site_xpos[3 * c->tip_site[i] + j];
      r[REC_FEET_VEL_WORLD_M_PER_S + 3 * i + j] = vel[3 + j];
      r[REC_CONTACT_FORCE_WORLD_N + 3 * i + j] = s->force_world[i][j];
    }
    r[REC_IN_CONTACT + i] = (double)s->in_contact[i];
  }
  for (i = 0; i < m->nq; ++i) r[REC_QPOS + i] = d->qpos[i];
  return 0;
}
