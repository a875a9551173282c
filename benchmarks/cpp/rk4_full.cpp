// A straightforward C++ port of railwind's right-hand side and RK4 step (src/railwind/physics/
// equations.py and integrator.py), for the speed comparison of benchmarks/bench_core.py.
//
// Same operations in the same order as the numba kernel, strict IEEE (build with
// -ffp-contract=off: no fused multiply-add, like numba without fast-math), so the final state
// can be checked bit for bit against railwind's. Not part of the package.
//
// Build: g++ -O3 -march=native -ffp-contract=off -std=c++17 rk4_full.cpp -o rk4_full
//        (bench_core.py writes params_index.h from railwind.physics.params first)
// Run:   rk4_full <input.bin> <n_steps> <repeats> <output.bin>
//        input: the binary blob bench_core.py writes (see read_input); output: the final state.
// Prints one line per repeat: microseconds per RK4 step (CPU time), recording every step.

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <vector>

#include "params_index.h"  // P_*, S_* indices of the packed parameter array (generated)

namespace {

constexpr int N_DOF = 31, N_STATE = 62, T0 = 16, C0 = 26;
constexpr int W_P = 0, W_Q = 1, W_FLANGE = 2, W_N = 3, W_LIFT = 4;
constexpr double DEG = 180.0 / M_PI;
constexpr int BOGIE[4] = {0, 0, 1, 1};
constexpr double BOGIE_SIGN[4] = {1.0, 1.0, -1.0, -1.0};
constexpr double AXLE_SIGN[4] = {1.0, -1.0, 1.0, -1.0};

struct Inputs {
  std::vector<double> p, minv, x0, irr_val, irr_slope, wind_along, wind_vert, aero_tab;
  double V, kappa, cant, s_car0, irr_s0, irr_ds, wind_t0, wind_dt, theta_w, dt;
  long n_irr, n_wind, n_tab;
};

struct Wheel {
  double v[5][8];
};

void hermite_eval(const Inputs& in, double s, double* val, double* slope) {
  const long n = in.n_irr;
  const double inv_ds = 1.0 / in.irr_ds;
  const double x = (s - in.irr_s0) * inv_ds;
  if (!(x >= 0.0)) {
    const double fill = (x != x) ? x : 0.0;
    for (int c = 0; c < 4; ++c) val[c] = slope[c] = fill;
    return;
  }
  if (x >= n - 1) {
    for (int c = 0; c < 4; ++c) {
      val[c] = in.irr_val[c * n + n - 1];
      slope[c] = 0.0;
    }
    return;
  }
  const long i = (long)x;
  const double t = x - i, t2 = t * t;
  const double h01 = t2 * (3.0 - 2.0 * t);
  const double h10 = (t2 * t - 2.0 * t2 + t) * in.irr_ds;
  const double h11 = (t2 * t - t2) * in.irr_ds;
  const double d01 = 6.0 * (t - t2) * inv_ds;
  const double d10 = 3.0 * t2 - 4.0 * t + 1.0;
  const double d11 = 3.0 * t2 - 2.0 * t;
  for (int c = 0; c < 4; ++c) {
    const double y0 = in.irr_val[c * n + i], dy = in.irr_val[c * n + i + 1] - y0;
    const double m0 = in.irr_slope[c * n + i], m1 = in.irr_slope[c * n + i + 1];
    val[c] = y0 + h01 * dy + h10 * m0 + h11 * m1;
    slope[c] = d01 * dy + d10 * m0 + d11 * m1;
  }
}

void aero_coefficients(const Inputs& in, double ang, double* cd, double* cl, double* cm) {
  const double* tab = in.aero_tab.data();
  const long n = in.n_tab;
  if (ang > 90.0) ang = 180.0 - ang;
  if (ang <= tab[0]) {
    *cd = tab[n], *cl = tab[2 * n], *cm = tab[3 * n];
    return;
  }
  if (ang >= tab[n - 1]) {
    *cd = tab[2 * n - 1], *cl = tab[3 * n - 1], *cm = tab[4 * n - 1];
    return;
  }
  long k = 0;
  while (tab[k + 1] < ang) ++k;
  const double h = tab[k + 1] - tab[k], f = (ang - tab[k]) / h;
  const double h00 = (1.0 + 2.0 * f) * (1.0 - f) * (1.0 - f);
  const double h10 = f * (1.0 - f) * (1.0 - f) * h;
  const double h01 = f * f * (3.0 - 2.0 * f);
  const double h11 = f * f * (f - 1.0) * h;
  auto row = [&](int r, long j) { return tab[r * n + j]; };
  *cd = h00 * row(1, k) + h10 * row(4, k) + h01 * row(1, k + 1) + h11 * row(4, k + 1);
  *cl = h00 * row(2, k) + h10 * row(5, k) + h01 * row(2, k + 1) + h11 * row(5, k + 1);
  *cm = h00 * row(3, k) + h10 * row(6, k) + h01 * row(3, k + 1) + h11 * row(6, k + 1);
}

inline void point(double y, double z, double ph, double th, double ps, double px, double py,
                  double pz, double kappa, double* d) {
  d[0] = th * pz - ps * py - kappa * px * py;
  d[1] = y + ps * px - ph * pz + 0.5 * kappa * px * px;
  d[2] = z + ph * py - th * px;
}

// One suspension unit between lower body A (block ia; a wheelset if a_ws) and body B (ib).
inline void add_unit(double* gf, const double* x, int ia, bool a_ws, double pax, double pay,
                     double paz, int ib, double pbx, double pby, double pbz, double kx,
                     double ky, double kz, double cx, double cy, double cz, double S0,
                     double kappa, bool pdelta) {
  const double* v = x + N_DOF;
  double ya = x[ia], za = x[ia + 1], pha = x[ia + 2], yad = v[ia], zad = v[ia + 1],
         phad = v[ia + 2], tha, thad, psa, psad;
  if (a_ws) {
    tha = thad = 0.0, psa = x[ia + 3], psad = v[ia + 3];
  } else {
    tha = x[ia + 3], thad = v[ia + 3], psa = x[ia + 4], psad = v[ia + 4];
  }
  double da[3], db[3], va[3], vb[3];
  point(ya, za, pha, tha, psa, pax, pay, paz, kappa, da);
  point(x[ib], x[ib + 1], x[ib + 2], x[ib + 3], x[ib + 4], pbx, pby, pbz, kappa, db);
  point(yad, zad, phad, thad, psad, pax, pay, paz, 0.0, va);
  point(v[ib], v[ib + 1], v[ib + 2], v[ib + 3], v[ib + 4], pbx, pby, pbz, 0.0, vb);
  const double ddx = db[0] - da[0], ddy = db[1] - da[1], ddz = db[2] - da[2];
  const double fx = kx * ddx + cx * (vb[0] - va[0]);
  const double fy = ky * ddy + cy * (vb[1] - va[1]);
  const double fz = kz * ddz + cz * (vb[2] - va[2]) - S0;
  const double thb = x[ib + 3], psb = x[ib + 4], phb = x[ib + 2];
  double qax, qay, qaz, qbx, qby, qbz, emx, emy;
  if (pdelta) {
    qax = pax + tha * paz - psa * pay, qay = pay + psa * pax - pha * paz;
    qaz = paz + pha * pay - tha * pax;
    qbx = pbx + thb * pbz - psb * pby, qby = pby + psb * pbx - phb * pbz;
    qbz = pbz + phb * pby - thb * pbx;
    emx = -0.5 * S0 * ddy, emy = 0.5 * S0 * ddx;
  } else {
    qax = pax, qay = pay, qaz = paz, qbx = pbx, qby = pby, qbz = pbz, emx = emy = 0.0;
  }
  gf[ia] += fy;
  gf[ia + 1] += fz;
  gf[ia + 2] += qay * fz - qaz * fy + emx;
  if (!a_ws) gf[ia + 3] += qaz * fx - qax * fz + emy;
  gf[a_ws ? ia + 3 : ia + 4] += qax * fy - qay * fx;
  gf[ib] -= fy;
  gf[ib + 1] -= fz;
  gf[ib + 2] += -(qby * fz - qbz * fy) + emx;
  gf[ib + 3] += -(qbz * fx - qbx * fz) + emy;
  gf[ib + 4] -= qbx * fy - qby * fx;
}

inline double alpha(double f_lin, double mu_n) {
  if (mu_n <= 0.0) return 0.0;
  const double beta = f_lin / mu_n;
  if (beta <= 3.0) return 1.0 - beta * (1.0 / 3.0) + beta * beta * (1.0 / 27.0);
  return 1.0 / beta;
}

void rhs(const Inputs& in, double t, const double* x, double* dx, double t0, Wheel& wheel,
         double* aero_out) {
  const double* p = in.p.data();
  const double V = in.V, kappa = in.kappa, cant = in.cant;
  double gf[N_DOF] = {0.0};
  const double g = p[P_G];
  const double a_nc = V * V * kappa - g * cant, g_n = g + V * V * kappa * cant;
  const bool pdelta = p[S_PDELTA] != 0.0;
  const double lw = p[P_LW], lc = p[P_LC], dp = p[P_DP], ds = p[P_DS];
  const double htp = p[P_HTP], hts = p[P_HTS], hcs = p[P_HCS];
  for (int iw = 0; iw < 4; ++iw) {
    const int it = T0 + 5 * BOGIE[iw];
    for (int side = 0; side < 2; ++side) {
      const double sg = 1.0 - 2.0 * side;
      add_unit(gf, x, 4 * iw, true, 0.0, sg * dp, 0.0, it, AXLE_SIGN[iw] * lw, sg * dp, -htp,
               p[P_KPX], p[P_KPY], p[P_KPZ], p[P_CPX], p[P_CPY], p[P_CPZ], p[P_S0P], kappa,
               pdelta);
    }
  }
  for (int ib = 0; ib < 2; ++ib) {
    const double s_i = ib == 0 ? 1.0 : -1.0;
    const int it = T0 + 5 * ib;
    for (int side = 0; side < 2; ++side) {
      const double sg = 1.0 - 2.0 * side;
      add_unit(gf, x, it, false, 0.0, sg * ds, hts, C0, s_i * lc, sg * ds, -hcs, p[P_KSX],
               p[P_KSY], p[P_KSZ], p[P_CSX], p[P_CSY], p[P_CSZ], p[P_S0S], kappa, pdelta);
    }
    if (p[S_BUMP] != 0.0) {  // secondary lateral bump stop
      double dt_[3], dc[3];
      point(x[it], x[it + 1], x[it + 2], x[it + 3], x[it + 4], 0.0, 0.0, hts, kappa, dt_);
      point(x[C0], x[C0 + 1], x[C0 + 2], x[C0 + 3], x[C0 + 4], s_i * lc, 0.0, -hcs, kappa, dc);
      const double d = dc[1] - dt_[1], gap = p[P_BS_GAP];
      double f = 0.0;
      if (d > gap) f = p[P_BS_K] * (d - gap);
      else if (d < -gap) f = p[P_BS_K] * (d + gap);
      if (f != 0.0) {
        gf[it] += f;
        gf[it + 2] += -hts * f;
        gf[C0] -= f;
        gf[C0 + 2] -= hcs * f;
        gf[C0 + 4] -= s_i * lc * f;
      }
    }
  }
  // wheel-rail contact
  const double r0 = p[P_R0], a = p[P_A], lam = p[P_LAM], mu = p[P_MU];
  const double f11 = p[P_F11], f12 = p[P_F12], f22 = p[P_F22], f33 = p[P_F33];
  const double Ps = p[P_PS], Krz = p[P_KRZ], Crz = p[P_CRZ];
  const bool hertz = p[S_CONTACT] != 0.0, flange = p[S_FLANGE] != 0.0;
  const int creep_mode = (int)p[S_CREEP];
  const double creepv = p[S_CREEPV], kf = p[P_KF], df = p[P_DF];
  const double s_car = in.s_car0 + V * (t - t0);
  const double inv_v = 1.0 / V, inv_r0 = 1.0 / r0, lam_r0 = lam * inv_r0, ps_krz = Ps / Krz;
  const double* v = x + N_DOF;
  for (int iw = 0; iw < 4; ++iw) {
    const int b = 4 * iw;
    double rv[4], rs[4];
    hermite_eval(in, s_car + BOGIE_SIGN[iw] * lc + AXLE_SIGN[iw] * lw, rv, rs);
    const double yw = x[b], zw = x[b + 1], phw = x[b + 2], psw = x[b + 3];
    const double ywd = v[b], zwd = v[b + 1], phwd = v[b + 2], pswd = v[b + 3];
    double fxs[2], fys[2], mzs[2], ns[2], es[2];
    const double xi_y = (ywd + r0 * phwd) * inv_v - psw;
    for (int side = 0; side < 2; ++side) {
      const double sk = 1.0 - 2.0 * side;
      const double e = yw - rv[side], ed = ywd - V * rs[side];
      const double dk = rv[2 + side] - (zw + sk * a * phw - sk * lam * e);
      const double dkd = V * rs[2 + side] - (zwd + sk * a * phwd - sk * lam * ed);
      double nk, lift;
      if (hertz) {
        const double comp = p[P_DELTA0] + dk;
        nk = comp <= 0.0 ? 0.0 : std::fmax(0.0, p[P_CH] * comp * std::sqrt(comp) + Crz * dkd);
        lift = -comp;
      } else {
        const double nel = Ps + Krz * dk;
        nk = nel <= 0.0 ? 0.0 : std::fmax(0.0, nel + Crz * dkd);
        lift = -(ps_krz + dk);
      }
      const double xi_x = -sk * (lam_r0 * e + a * pswd * inv_v - a * kappa);
      const double xi_sp = (pswd - V * kappa) * inv_v - sk * lam_r0;
      fxs[side] = -f33 * xi_x;
      fys[side] = -f11 * xi_y - f12 * xi_sp;
      mzs[side] = f12 * xi_y - f22 * xi_sp;
      ns[side] = nk, es[side] = e;
      wheel.v[W_N][2 * iw + side] = nk;
      wheel.v[W_LIFT][2 * iw + side] = lift;
    }
    double al = 1.0, ar = 1.0;
    if (creep_mode == 1) {
      al = alpha(std::sqrt(fxs[0] * fxs[0] + fys[0] * fys[0]), mu * ns[0]);
      ar = alpha(std::sqrt(fxs[1] * fxs[1] + fys[1] * fys[1]), mu * ns[1]);
    } else if (creep_mode == 2) {
      const double fl = std::sqrt(fxs[0] * fxs[0] + fys[0] * fys[0]);
      const double fr = std::sqrt(fxs[1] * fxs[1] + fys[1] * fys[1]);
      al = ar = alpha(fl + fr, mu * (ns[0] + ns[1]));
    }
    if (ns[0] == 0.0) al = 0.0;
    if (ns[1] == 0.0) ar = 0.0;
    double fcy = 0.0, fcz = 0.0, mcx = 0.0, mcz = 0.0;
    for (int side = 0; side < 2; ++side) {
      const double sk = 1.0 - 2.0 * side, als = side == 0 ? al : ar;
      const double fx = als * fxs[side], fy = als * fys[side], mz = als * mzs[side];
      const double nk = ns[side], e = es[side];
      const double fty = fx * psw + fy, delta = lam + sk * phw;
      double ff = 0.0;
      if (flange) {
        if (side == 0 && e > df) ff = -kf * (e - df);
        else if (side == 1 && e < -df) ff = -kf * (e + df);
      }
      const double qk = fty - sk * nk * delta + ff;
      const double pk = nk + creepv * sk * delta * fty;
      const double rk = r0 + sk * lam * e;
      fcy += qk;
      fcz += pk;
      mcx += (sk * a + rv[side] - yw) * pk + rk * qk;
      mcz += -sk * a * fx + mz;
      wheel.v[W_P][2 * iw + side] = pk;
      wheel.v[W_Q][2 * iw + side] = qk;
      wheel.v[W_FLANGE][2 * iw + side] = ff;
    }
    mcz += a * lam * psw * (ns[0] + ns[1]);
    const double mw = p[P_MW];
    const double gyro = p[S_GYRO] != 0.0 ? p[P_IWY] * V * inv_r0 : 0.0;
    gf[b] += fcy + mw * a_nc;
    gf[b + 1] += fcz - mw * g_n;
    gf[b + 2] += mcx + gyro * (pswd - V * kappa);
    gf[b + 3] += mcz - gyro * phwd;
  }
  const double mt = p[P_MT], mc = p[P_MC];
  for (int ib = 0; ib < 2; ++ib) {
    gf[T0 + 5 * ib] += mt * a_nc;
    gf[T0 + 5 * ib + 1] -= mt * g_n;
  }
  // wind: linear interpolation of the samples, relative-wind or paper loads
  const double u_t = (t - in.wind_t0) / in.wind_dt;
  const long nw = in.n_wind;
  double ua, uv;
  if (u_t <= 0.0) {
    ua = in.wind_along[0], uv = in.wind_vert[0];
  } else if (u_t >= nw - 1) {
    ua = in.wind_along[nw - 1], uv = in.wind_vert[nw - 1];
  } else {
    const long kw = (long)u_t;
    const double fw = u_t - kw;
    ua = in.wind_along[kw] + fw * (in.wind_along[kw + 1] - in.wind_along[kw]);
    uv = in.wind_vert[kw] + fw * (in.wind_vert[kw + 1] - in.wind_vert[kw]);
  }
  double q, yaw;
  if ((int)p[S_WINDMODE] == 0) {
    q = 0.5 * p[P_RHO] * (ua * ua + uv * uv);
    yaw = in.theta_w * DEG;
  } else {
    const double vx = ua * std::cos(in.theta_w) - V, vy = ua * std::sin(in.theta_w);
    q = 0.5 * p[P_RHO] * (vx * vx + vy * vy + uv * uv);
    yaw = std::atan2(vy, -vx) * DEG;
    if (yaw < 0.0) yaw = -yaw;
  }
  double cd, cl, cm;
  aero_coefficients(in, yaw, &cd, &cl, &cm);
  const double sgn = p[S_WINDTO];
  const double fd = sgn * q * cd * p[P_AREF_D], fl = q * cl * p[P_AREF_L];
  const double mov = sgn * q * cm * p[P_AREF_M];
  aero_out[0] = fd, aero_out[1] = fl, aero_out[2] = mov, aero_out[3] = ua, aero_out[4] = yaw;
  gf[C0] += mc * a_nc + fd;
  gf[C0 + 1] += -mc * g_n + fl;
  gf[C0 + 2] -= mov;
  for (int i = 0; i < N_DOF; ++i) {
    dx[i] = x[N_DOF + i];
    dx[N_DOF + i] = gf[i] * in.minv[i];
  }
}

// Outcome checks of railwind.physics.integrator.check_outcome (lift timers, derailment,
// overturning, divergence guards); returns the status code.
int check_outcome(double t, const double* x, const double* k1, const Wheel& w, double* ev,
                  double dt, double hf) {
  int status = 0;
  const bool fresh = t > ev[8];
  ev[8] = t;
  bool any_lift = false;
  for (int k = 0; k < 8; ++k)
    if (w.v[W_N][k] == 0.0) {
      any_lift = true;
      if (w.v[W_LIFT][k] > hf) status = 2, ev[7] = k;
    }
  if (any_lift && fresh) {
    ev[5] += 1.0;
    if (std::isnan(ev[4])) ev[4] = t;
  }
  for (int b = 0; b < 2; ++b)
    for (int side = 0; side < 2; ++side) {
      const int slot = 2 * b + side;
      if (w.v[W_N][4 * b + side] == 0.0 && w.v[W_N][4 * b + 2 + side] == 0.0) {
        if (fresh) ev[slot] += dt;
        if (ev[slot] >= 0.10 - 0.5 * dt && status == 0) status = 3, ev[7] = slot;
      } else {
        ev[slot] = 0.0;
      }
    }
  if (std::fabs(x[C0 + 2]) >= 0.10 && status == 0) status = 3, ev[7] = -1;
  for (int i = 0; i < N_STATE; ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(k1[i])) return 1;
    if (i < N_DOF && std::fabs(x[i]) > 1.0) return 1;
    if (i >= N_DOF) {
      const int j = i - N_DOF;  // angles: roll, pitch, yaw rows of each body
      const bool is_angle = j < 16 ? (j % 4) >= 2 : ((j - 16) % 5) >= 2;
      if (std::fabs(k1[i]) > (is_angle ? 2.0e4 : 2.0e3)) return 1;
    }
  }
  return status;
}

// RK4 with outcome checks, recording state, wheel quantities and loads every step.
int integrate(const Inputs& in, double* x, long n_steps, double* out_x, Wheel* out_wheel,
              double* out_aero, double* ev) {
  double k1[N_STATE], k2[N_STATE], k3[N_STATE], k4[N_STATE], xt[N_STATE], aero[5], sa[5];
  Wheel wheel, sw;
  const double dt = in.dt, h2 = 0.5 * dt, t_start = 0.0, hf = in.p[P_HF];
  for (long step = 0; step <= n_steps; ++step) {
    const double t = t_start + step * dt;
    rhs(in, t, x, k1, t_start, wheel, aero);
    const int status = check_outcome(t, x, k1, wheel, ev, dt, hf);
    for (int i = 0; i < N_STATE; ++i) out_x[step * N_STATE + i] = x[i];
    out_wheel[step] = wheel;
    for (int r = 0; r < 5; ++r) out_aero[step * 5 + r] = aero[r];
    if (status != 0) return status;
    if (step == n_steps) break;
    for (int i = 0; i < N_STATE; ++i) xt[i] = x[i] + h2 * k1[i];
    rhs(in, t + h2, xt, k2, t_start, sw, sa);
    for (int i = 0; i < N_STATE; ++i) xt[i] = x[i] + h2 * k2[i];
    rhs(in, t + h2, xt, k3, t_start, sw, sa);
    for (int i = 0; i < N_STATE; ++i) xt[i] = x[i] + dt * k3[i];
    rhs(in, t + dt, xt, k4, t_start, sw, sa);
    for (int i = 0; i < N_STATE; ++i)
      x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  }
  return 0;
}

std::vector<double> read_block(FILE* f) {
  long n = 0;
  if (std::fread(&n, sizeof(long), 1, f) != 1) std::exit(2);
  std::vector<double> v(n);
  if (std::fread(v.data(), sizeof(double), n, f) != (size_t)n) std::exit(2);
  return v;
}

void set_scalars(Inputs& in, const double* s) {
  in.V = s[0], in.kappa = s[1], in.cant = s[2], in.s_car0 = s[3], in.irr_s0 = s[4];
  in.irr_ds = s[5], in.wind_t0 = s[6], in.wind_dt = s[7], in.theta_w = s[8], in.dt = s[9];
}

// Input: blocks [count (int64), float64 values]: scalars, p, minv, x0, irr_val (4, n),
// irr_slope, wind_along, wind_vert, aero_tab (7, n).
Inputs read_input(const char* path) {
  FILE* f = std::fopen(path, "rb");
  if (!f) std::exit(2);
  Inputs in;
  set_scalars(in, read_block(f).data());
  in.p = read_block(f), in.minv = read_block(f), in.x0 = read_block(f);
  in.irr_val = read_block(f), in.irr_slope = read_block(f);
  in.wind_along = read_block(f), in.wind_vert = read_block(f), in.aero_tab = read_block(f);
  in.n_irr = (long)in.irr_val.size() / 4, in.n_wind = (long)in.wind_along.size();
  in.n_tab = (long)in.aero_tab.size() / 7;
  std::fclose(f);
  return in;
}

}  // namespace

// In-process interface (bench_core.py builds this file as a shared library and calls it through
// ctypes, interleaved with the numba kernels): the inputs are copied once into a handle, then
// each rk4_run integrates from the state x (written in place) into the caller's output arrays
// (rows of 62, 5 x 8 and 5 doubles, n_steps + 1 rows), as railwind's kernel does.
extern "C" {
void* rk4_create(const double* scalars, const double* p, long n_p, const double* minv,
                 const double* irr_val, const double* irr_slope, long n_irr,
                 const double* wind_along, const double* wind_vert, long n_wind,
                 const double* aero_tab, long n_tab) {
  Inputs* in = new Inputs;
  set_scalars(*in, scalars);
  in->p.assign(p, p + n_p);
  in->minv.assign(minv, minv + N_DOF);
  in->irr_val.assign(irr_val, irr_val + 4 * n_irr);
  in->irr_slope.assign(irr_slope, irr_slope + 4 * n_irr);
  in->wind_along.assign(wind_along, wind_along + n_wind);
  in->wind_vert.assign(wind_vert, wind_vert + n_wind);
  in->aero_tab.assign(aero_tab, aero_tab + 7 * n_tab);
  in->n_irr = n_irr, in->n_wind = n_wind, in->n_tab = n_tab;
  return in;
}

int rk4_run(void* h, double* x, long n_steps, double* out_x, double* out_wheel, double* out_aero,
            double* ev) {
  return integrate(*static_cast<Inputs*>(h), x, n_steps, out_x, reinterpret_cast<Wheel*>(out_wheel),
                   out_aero, ev);
}

void rk4_free(void* h) { delete static_cast<Inputs*>(h); }
}

#ifndef RK4_NO_MAIN
int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: %s input.bin n_steps repeats output.bin\n", argv[0]);
    return 2;
  }
  const Inputs in = read_input(argv[1]);
  const long n_steps = std::atol(argv[2]);
  const int repeats = std::atoi(argv[3]);
  std::vector<double> out_x((n_steps + 1) * N_STATE), out_aero((n_steps + 1) * 5), x(N_STATE);
  std::vector<Wheel> out_wheel(n_steps + 1);
  int status = 0;
  for (int r = 0; r < repeats; ++r) {
    x = in.x0;
    double ev[9] = {0, 0, 0, 0, NAN, 0, 0, -1, -INFINITY};
    const std::clock_t c0 = std::clock();
    status = integrate(in, x.data(), n_steps, out_x.data(), out_wheel.data(), out_aero.data(), ev);
    const double cpu = double(std::clock() - c0) / CLOCKS_PER_SEC;
    std::printf("%.6f\n", cpu / n_steps * 1e6);
  }
  FILE* f = std::fopen(argv[4], "wb");
  std::fwrite(x.data(), sizeof(double), N_STATE, f);
  std::fwrite(&out_wheel[n_steps], sizeof(Wheel), 1, f);
  std::fclose(f);
  return status;
}
#endif
