/* The per-step force laws of docs/model.md as native MuJoCo callbacks.
 *
 * The same laws as rlv_mujoco/forces.py (scalar_damper_law, scalar_contact_law) and the same
 * stepping as landing._Stepper, in C: MuJoCo's Python bindings install a ctypes function pointer
 * as mjcb_control / mjcb_act_bias without taking the GIL, so a landing costs little more than
 * MuJoCo's own stepping. Tests check that both implementations give the same trajectory.
 *
 * No MuJoCo header is needed: landing.py hands over pointers to the MjData arrays it reads and
 * writes (they stay put for the life of an MjData) and to mj_geomDistance. The callbacks are
 * process-global like MuJoCo's own; landing.py installs them for one run under a lock.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#define LEGS 4
#define MAX_ACTUATORS 64

typedef double (*geom_distance_fn)(const void *m, const void *d, int geom1, int geom2,
                                   double distmax, double *fromto);

typedef struct {
    /* damper */
    double air_area, p0, v0, gamma, p_atm, min_volume, oil_comp, oil_ext, seal0, seal_v;
    double stroke_limit, stop_stiffness, preload, lock_length;
    /* contact */
    double stiffness, exponent, damping, depth, mu_static, mu_dynamic, v_static, v_dynamic;
    double dt, dist_max;
    int nq, nv, steps, k, root, ground, touching;
    int pads[LEGS], shells[LEGS], sites_c[LEGS];
    int act_leg[MAX_ACTUATORS];
    int hard_sites[3 * LEGS];  /* sites A0..A3, B0..B3, C0..C3 */
    geom_distance_fn geom_distance;
    /* MjData arrays */
    double *qpos, *qvel, *ten_length, *ten_velocity, *site_xpos, *cvel, *subtree_com, *xfrc;
    /* records, (steps + 1) rows each; rec_sites (world A, B, C) may be NULL: not recorded */
    double *rec_qpos, *rec_qvel, *rec_length, *rec_rate, *rec_strut, *rec_distance, *rec_contact;
    double *rec_sites;
    double current[LEGS];
    double contact_dissipated;
} rlv_state;

static rlv_state *state = NULL;

void rlv_bind(rlv_state *s) { state = s; }

static double damper_force(const rlv_state *s, double stroke, double rate) {
    double force;
    if (stroke > 0.0) {
        double volume = s->v0 - s->air_area * stroke;
        if (volume < s->min_volume) volume = s->min_volume;
        force = s->air_area * (s->p0 * pow(s->v0 / volume, s->gamma) - s->p_atm);
        if (stroke > s->stroke_limit) force += s->stop_stiffness * (stroke - s->stroke_limit);
    } else {
        force = s->preload + s->stop_stiffness * stroke;
    }
    return force + (rate >= 0.0 ? s->oil_comp : s->oil_ext) * rate * fabs(rate)
           + s->seal0 * tanh(rate / s->seal_v);
}

static void contact_law(const rlv_state *s, double q, double rate, double slip,
                        double *normal, double *mu) {
    double u = q / s->depth;
    if (u > 1.0) u = 1.0;
    double f = s->stiffness * pow(q, s->exponent) + s->damping * u * u * (3.0 - 2.0 * u) * rate;
    *normal = f < 0.0 ? 0.0 : f;
    if (slip <= s->v_static) {
        u = (slip + s->v_static) / (2.0 * s->v_static);
        *mu = -(s->mu_static - 2.0 * s->mu_static * u * u * (3.0 - 2.0 * u));
    } else if (slip < s->v_dynamic) {
        u = (slip - s->v_static) / (s->v_dynamic - s->v_static);
        *mu = s->mu_static + (s->mu_dynamic - s->mu_static) * u * u * (3.0 - 2.0 * u);
    } else {
        *mu = s->mu_dynamic;
    }
}

void rlv_control(const void *m, void *d) {
    rlv_state *s = state;
    if (s == NULL || s->k > s->steps) return;
    int k = s->k++;
    memcpy(s->rec_qpos + (size_t)k * s->nq, s->qpos, sizeof(double) * s->nq);
    memcpy(s->rec_qvel + (size_t)k * s->nv, s->qvel, sizeof(double) * s->nv);
    if (s->rec_sites != NULL) {
        double *sites = s->rec_sites + (size_t)k * 3 * LEGS * 3;
        for (int j = 0; j < 3 * LEGS; j++) memcpy(sites + 3 * j, s->site_xpos + 3 * s->hard_sites[j], sizeof(double) * 3);
    }
    for (int i = 0; i < LEGS; i++) {
        double length = s->ten_length[i], rate = s->ten_velocity[i];
        s->rec_length[k * LEGS + i] = length;
        s->rec_rate[k * LEGS + i] = rate;
        s->current[i] = damper_force(s, s->lock_length - length, -rate);
        s->rec_strut[k * LEGS + i] = s->current[i];
    }
    double fromto[LEGS][6], dist[LEGS];
    int any = 0;
    for (int i = 0; i < LEGS; i++) {
        dist[i] = s->geom_distance(m, d, s->pads[i], s->ground, s->dist_max, fromto[i]);
        s->rec_distance[k * LEGS + i] = dist[i];
        if (dist[i] < 0.0) any = 1;
    }
    double *contact = s->rec_contact + (size_t)k * LEGS * 3;
    memset(contact, 0, sizeof(double) * LEGS * 3);
    if (!any && !s->touching) return;
    const double *com = s->subtree_com + 3 * s->root;
    for (int i = 0; i < LEGS; i++) {
        double *applied = s->xfrc + 6 * s->shells[i];
        applied[0] = applied[1] = applied[2] = 0.0;
        if (dist[i] >= 0.0) continue;
        const double *c = s->site_xpos + 3 * s->sites_c[i];
        const double *g = fromto[i] + 3;  /* nearest points: pad, then ground */
        double n[3] = {c[0] - g[0], c[1] - g[1], c[2] - g[2]};
        double norm = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        n[0] /= norm; n[1] /= norm; n[2] /= norm;
        /* velocity of C from the shell's com-based velocity, as mj_objectVelocity does */
        const double *w = s->cvel + 6 * s->shells[i];
        double r[3] = {c[0] - com[0], c[1] - com[1], c[2] - com[2]};
        double v[3] = {w[3] + w[1] * r[2] - w[2] * r[1], w[4] + w[2] * r[0] - w[0] * r[2],
                       w[5] + w[0] * r[1] - w[1] * r[0]};
        double vn = v[0] * n[0] + v[1] * n[1] + v[2] * n[2];
        double t[3] = {v[0] - vn * n[0], v[1] - vn * n[1], v[2] - vn * n[2]};
        double slip = sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
        double q = -dist[i], q_rate = -vn, normal, mu;
        contact_law(s, q, q_rate, slip, &normal, &mu);
        double friction = slip > 0.0 ? mu * normal / slip : 0.0;
        for (int j = 0; j < 3; j++) {
            applied[j] = normal * n[j] - friction * t[j];
            contact[3 * i + j] = applied[j];
        }
        /* power lost in the contact: normal force beyond the spring part, and friction */
        double spring = s->stiffness * pow(q, s->exponent);
        s->contact_dissipated += ((normal - spring) * q_rate + mu * normal * slip) * s->dt;
    }
    s->touching = any;
}

double rlv_act_bias(const void *m, const void *d, int actuator) {
    (void)m; (void)d;
    rlv_state *s = state;
    if (s == NULL || actuator < 0 || actuator >= MAX_ACTUATORS || s->act_leg[actuator] < 0) return 0.0;
    return s->current[s->act_leg[actuator]];
}

/* An importable module, so setuptools builds this file for the platform like any extension;
 * landing.py loads it with ctypes by its path. */
static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_laws", "native force laws (ctypes)", -1, NULL};
PyMODINIT_FUNC PyInit__laws(void) { return PyModule_Create(&module); }
