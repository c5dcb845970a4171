/* The Section V control law of the NCS emulator in plain C (C99, usable from C++), shared by the
 * two external-controller examples (docs/EXTERNAL.md). It reproduces the emulator's C++
 * controller operation for operation (controller/gains.cpp, controller/backstepping.cpp,
 * controller/controller_unit.cpp), so a lockstep run with it equals ncs-sim to rounding:
 *   (19)-(22) errors z^q and the virtual controls on x^q (set point x_s: z_1 = x_1 - x_s),
 *   (24) v = alpha_n^q - psi(x^q) - theta_hat phi(x^q),
 *   (25) theta_hat += dt Proj(Gamma phi(x^q) z_n^q) (explicit Euler), then the radial map back
 *        into the ball |theta_hat| <= L_theta.
 * Plant model of Section V (the QBot): psi = 0, phi = -x2^2 (or -x2|x2|), one unknown
 * parameter; integrator chain of order n = 2..32 (gains c_1..c_n). */
#ifndef NCS_EXAMPLE_SECTION5_LAW_H
#define NCS_EXAMPLE_SECTION5_LAW_H

#include <float.h>
#include <math.h>
#include <string.h>

#define MAXN 32

/* The law's constants and its one state, the estimate theta_hat (r = 1). */
struct ncs_law {
  int n;
  double c[MAXN];
  double A[MAXN][MAXN]; /* backstepping_gains(c): d alpha_i / d x_k (controller/gains.cpp) */
  double gamma, L, setpoint;
  int abs_damping;
  double theta_hat;
};

static inline void ncs_law_gains(struct ncs_law* w) {
  double z[MAXN], z_prev[MAXN], a[MAXN];
  memset(z, 0, sizeof z);
  int n = w->n;
  memset(w->A, 0, sizeof w->A);
  z[0] = 1.0;
  for (int k = 0; k < n; ++k) w->A[0][k] = -w->c[0] * z[k];
  for (int i = 1; i < n; ++i) {
    memcpy(z_prev, z, sizeof z);
    for (int k = 0; k < n; ++k) z[k] = -w->A[i - 1][k];
    z[i] += 1.0;
    for (int k = 0; k < n; ++k) a[k] = -w->c[i] * z[k] - z_prev[k];
    for (int k = 0; k < i; ++k) a[k + 1] += w->A[i - 1][k];
    for (int k = 0; k < n; ++k) w->A[i][k] = a[k];
  }
}

struct step_out {
  double v, alpha_n, V, z[MAXN], theta_used;
};

/* One step of (19)-(25) on x^q with step length dt; moves theta_hat on. */
static inline void ncs_law_step(struct ncs_law* w, const double* xq, double dt, struct step_out* o) {
  const int n = w->n;
  double alpha;
  o->z[0] = xq[0] - w->setpoint; /* (19) */
  alpha = -w->c[0] * o->z[0];    /* (21) */
  for (int i = 1; i < n; ++i) {
    double sum = 0.0;
    o->z[i] = xq[i] - alpha; /* (20) */
    for (int k = 0; k < i; ++k) sum += w->A[i - 1][k] * xq[k + 1];
    alpha = -w->c[i] * o->z[i] - o->z[i - 1] + sum; /* (22) */
  }
  o->alpha_n = alpha;
  {
    double s = 0.0;
    for (int i = 0; i < n; ++i) s += o->z[i] * o->z[i];
    o->V = 0.5 * s;
  }
  {
    const double x2 = xq[1];
    const double psi = 0.0;
    const double phi = w->abs_damping ? -(x2 * fabs(x2)) : -(x2 * x2);
    const double th = w->theta_hat;
    double tau, p, next;
    o->theta_used = th;
    o->v = o->alpha_n - psi - th * phi; /* (24) */
    tau = w->gamma * phi;
    tau *= o->z[n - 1]; /* (25) tau = Gamma phi z_n */
    {                   /* (25) projection onto the ball ||theta|| <= L */
      const double P = th * th - w->L * w->L;
      const double gtau = th * tau;
      if (P < 0.0 || gtau <= 0.0) {
        p = tau;
      } else {
        const double Gg = w->gamma * th;
        const double gGg = th * Gg;
        p = tau - Gg * (gtau / gGg);
      }
    }
    next = th + dt * p; /* explicit Euler step */
    {                   /* radial map back into the ball */
      const double nrm = sqrt(next * next);
      if (nrm > w->L) {
        next *= w->L / nrm;
        while (sqrt(next * next) > w->L) next *= (1.0 - DBL_EPSILON);
      }
    }
    w->theta_hat = next;
  }
}

#endif
