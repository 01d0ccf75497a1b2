/* The whole-robot coupling substep in C: the same steps, in the same order and with the
 * same arithmetic, as WholeRobotPlant.substep in whole_robot.py (the reference; a test
 * holds the two together). Appended by whole_robot.py to the CasADi-generated transmission
 * functions (hamr_plant_tick_ext_batch, hamr_leg_pose_batch) and linked against the
 * libmujoco of the installed mujoco wheel. */
#include <math.h>
#include <mujoco/mujoco.h>

#define NL 4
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
  double k, bn;         /* floor law of the prediction (0 without it) */
  double h;
  int ext0;             /* column of ext_force_x_N */
  int n_params;
  int n_states;
} hamr_whole_cfg;

typedef struct {
  double pose[NL][NPOSE];
  double alpha[NL][2];
  double force_world[NL][3];
  double force_hip[NL][3];
  double normal_hip[NL][3];
  double pen[NL];
  int in_contact[NL];
  int cur;
} hamr_whole_state;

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

/* n_sub substeps with the amplifier commands v (4 x 2) held; x0, x1 the two state
 * buffers (4 x n_states), s->cur the current one. Returns 0, or 1 if a native call failed. */
int hamr_whole_substeps(const mjModel *m, mjData *d, const hamr_whole_cfg *c,
                        hamr_whole_state *s, double *x0, double *x1, const double *v,
                        double *p, int n_sub) {
  int k, i, j;
  for (k = 0; k < n_sub; ++k) {
    double vel0[6] = {0, 0, 0, 0, 0, 0};
    const double *rot;
    double *xs[2];
    double rates[NL][2];
    xs[0] = x0;
    xs[1] = x1;
    for (i = 0; i < NL; ++i)
      for (j = 0; j < 2; ++j) d->qfrc_applied[c->dadr[i][j]] = c->armature[i][j] * s->alpha[i][j];
    if (c->floating)
      for (j = 0; j < 6; ++j) vel0[j] = d->qvel[j];
    mj_step(m, d);
    mj_rnePostConstraint(m, d);
    rot = d->xmat + 9 * c->chassis;
    for (i = 0; i < NL; ++i) {
      const double *fw = d->cfrc_ext + 6 * c->leg_body[i] + 3;
      const double *tip = d->site_xpos + 3 * c->tip_site[i];
      double fb[3], nb[3], vh[3], fn, vn, gap, *pr = p + i * c->n_params + c->ext0;
      double mir[3];
      mir[0] = 1.0; mir[1] = c->side[i]; mir[2] = 1.0;
      for (j = 0; j < 3; ++j) s->force_world[i][j] = fw[j];
      s->in_contact[i] = (fw[0] * c->floor_n[0] + fw[1] * c->floor_n[1] + fw[2] * c->floor_n[2]) > 0.0;
      s->pen[i] = c->radius - (tip[0] * c->floor_n[0] + tip[1] * c->floor_n[1] + tip[2] * c->floor_n[2]);
      for (j = 0; j < 3; ++j) {   /* R^T f, R^T n; hip frame: y outward */
        fb[j] = (rot[j] * fw[0] + rot[3 + j] * fw[1] + rot[6 + j] * fw[2]) * mir[j];
        nb[j] = (rot[j] * c->floor_n[0] + rot[3 + j] * c->floor_n[1] + rot[6 + j] * c->floor_n[2]) * mir[j];
        s->force_hip[i][j] = fb[j];
        s->normal_hip[i][j] = nb[j];
      }
      if (c->floating) {
        double r[3], w0 = vel0[3], w1 = vel0[4], w2 = vel0[5], cr[3];
        for (j = 0; j < 3; ++j) r[j] = s->pose[i][4 + j] * mir[j] + c->hip[i][j];
        cr[0] = w1 * r[2] - w2 * r[1];
        cr[1] = w2 * r[0] - w0 * r[2];
        cr[2] = w0 * r[1] - w1 * r[0];
        for (j = 0; j < 3; ++j)
          vh[j] = (rot[j] * vel0[0] + rot[3 + j] * vel0[1] + rot[6 + j] * vel0[2] + cr[j]) * mir[j]
                  + s->pose[i][7 + j];
      } else {
        for (j = 0; j < 3; ++j) vh[j] = s->pose[i][7 + j];
      }
      fn = fb[0] * nb[0] + fb[1] * nb[1] + fb[2] * nb[2];
      vn = vh[0] * nb[0] + vh[1] * nb[1] + vh[2] * nb[2];
      gap = c->k * s->pen[i] - c->bn * vn;
      for (j = 0; j < 3; ++j) pr[j] = fb[j];
      pr[3] = s->in_contact[i] ? fn : (gap < 0.0 ? gap : 0.0);
      for (j = 0; j < 6; ++j) pr[4 + j] = s->pose[i][4 + j];
      for (j = 0; j < 3; ++j) pr[10 + j] = vh[j] - nb[j] * vn;
      for (j = 0; j < 3; ++j) pr[13 + j] = nb[j];
    }
    if (hamr_plant_tick_ext_batch(NL, xs[s->cur], v, p, xs[1 - s->cur])) return 1;
    s->cur = 1 - s->cur;
    for (i = 0; i < NL; ++i) { rates[i][0] = s->pose[i][2]; rates[i][1] = s->pose[i][3]; }
    if (hamr_leg_pose_batch(NL, xs[s->cur], p, &s->pose[0][0])) return 1;
    for (i = 0; i < NL; ++i)
      for (j = 0; j < 2; ++j) s->alpha[i][j] = (s->pose[i][2 + j] - rates[i][j]) * (1.0 / c->h);
    sync_legs(c, d, s);
  }
  return 0;
}
