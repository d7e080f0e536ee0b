// mic-pin's native plant step (mic_pin.sim._plant_step; glue: mic_pin/sim/native.py): one physics step of the
// closed-chain plant (RK2 or RK4; semi-implicit Euler is not here) and its control tick's dynamics, in one call each.
//
// PlantStep(model, constraints, prox, dt, integrator, iv, planar, force settings, grasp constants) holds one
// pinocchio::Model (deserialised from the text archive that pin.Model.saveToString() writes), its Data, the grasps'
// RigidConstraintModel / Data (built as mic_pin.sim.model.build_plant_model builds them) and the plant's force
// kernel (mic_pin.sim.kernels.object_forces_packed without springs: the joints' limit and friction torques and the
// walls' penalty contacts, from its packed settings). step(q, v, tau0, a0, held) runs the integrator of
// mic_pin.sim.integrators.rk4_step / rk2_step with the same operations in the same order:
//   a0 = constraintDynamics(q, v, tau0) unless given; per later stage, q_s = integrate(q, theta_s),
//   tau_s = the force kernel at (q_s, v_s) from held, a_s = constraintDynamics(q_s, v_s, tau_s); the stage and
//   final combinations of mic_pin.sim.kernels (rk_first, rk_next, rk4_final, dexp_inv_kernel);
// and returns the new (q, v). tick(q, v, tau_base) is the control tick: the interaction at (q, v) (the force kernel
// from zero: what mic_pin.sim.forces.InteractionModel.evaluate reports), the constrained dynamics under
// tau_base + its generalised force and the sensed constraint wrenches (mic_pin.sim.kernels.constraint_wrenches);
// a step from that same (q, v) that is not given a0
// re-solves the tick's factorisation for tau0 (the proximal loop of pinocchio::constraintDynamics on its own
// factorisation, right-hand side and nle, which depend on (q, v) only: the doubles a fresh call computes).
// The same Eigen and Pinocchio code with the same flags as the pin wheel, and the numba kernels' scalar operations
// in their order (no FMA contraction on x86-64 without -march): the same doubles as the Python step
// (tests/test_native_plant.py).
//
// Header-only Pinocchio, as controllers/cpp/arm_batch.cpp (see mic_pin/native_build.py).

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/constrained-dynamics.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/serialization.hpp>

#include "model_cache.hpp"

#include <pybind11/pybind11.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <utility>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

namespace py = pybind11;
using Model = pinocchio::Model;
using Data = pinocchio::Data;
using Vec = Eigen::VectorXd;
using Map = Eigen::Map<Vec>;
using CMap = Eigen::Map<const Vec>;
using Mat4 = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;
using DArray = py::array_t<double, py::array::c_style>;
// (six-dimensional, joint1 id, joint1 placement, joint2 id, joint2 placement, Baumgarte Kp, Kd)
using ConstraintSpec = std::tuple<bool, long, std::array<double, 16>, long, std::array<double, 16>, double, double>;

namespace
{
  pinocchio::SE3 se3(const std::array<double, 16> & h)
  {
    Eigen::Map<const Mat4> H(h.data());
    return pinocchio::SE3(H.block<3, 3>(0, 0), H.block<3, 1>(0, 3));
  }

  /// A C-contiguous float64 vector of size n (no copy), else invalid_argument naming `what`.
  const double * vec_in(py::handle h, py::ssize_t n, const char * what)
  {
    if (py::isinstance<py::array_t<double>>(h))
    {
      auto a = py::reinterpret_borrow<py::array>(h);
      if (a.ndim() == 1 && (a.flags() & py::array::c_style) && a.shape(0) == n)
        return static_cast<const double *>(a.data());
    }
    throw std::invalid_argument(
      std::string(what) + " must be a C-contiguous float64 vector of size " + std::to_string(n));
  }

  /// out = dexp^-1_theta v (mic_pin.sim.kernels.dexp_inv_kernel: the object joint's entries from iv).
  void dexp_inv(const double * theta, const double * v, int nv, int iv, bool planar, double * out)
  {
    for (int j = 0; j < nv; ++j)
      out[j] = v[j];
    if (planar)
    {
      const double tx = theta[iv], ty = theta[iv + 1], tw = theta[iv + 2];
      const double ux = v[iv], uy = v[iv + 1], uw = v[iv + 2];
      const double a0 = -tw * uy + ty * uw, a1 = tw * ux - tx * uw;
      const double b0 = -tw * a1, b1 = tw * a0;
      out[iv] = ux + 0.5 * a0 + b0 / 12.0;
      out[iv + 1] = uy + 0.5 * a1 + b1 / 12.0;
      out[iv + 2] = uw;
      return;
    }
    const double r0 = theta[iv], r1 = theta[iv + 1], r2 = theta[iv + 2];
    const double p0 = theta[iv + 3], p1 = theta[iv + 4], p2 = theta[iv + 5];
    const double v0 = v[iv], v1 = v[iv + 1], v2 = v[iv + 2], w0 = v[iv + 3], w1 = v[iv + 4], w2 = v[iv + 5];
    const double c0 = p1 * v2 - p2 * v1 + r1 * w2 - r2 * w1;
    const double c1 = p2 * v0 - p0 * v2 + r2 * w0 - r0 * w2;
    const double c2 = p0 * v1 - p1 * v0 + r0 * w1 - r1 * w0;
    const double c3 = p1 * w2 - p2 * w1, c4 = p2 * w0 - p0 * w2, c5 = p0 * w1 - p1 * w0;
    const double e0 = p1 * c2 - p2 * c1 + r1 * c5 - r2 * c4;
    const double e1 = p2 * c0 - p0 * c2 + r2 * c3 - r0 * c5;
    const double e2 = p0 * c1 - p1 * c0 + r0 * c4 - r1 * c3;
    const double e3 = p1 * c5 - p2 * c4, e4 = p2 * c3 - p0 * c5, e5 = p0 * c4 - p1 * c3;
    out[iv] = v0 + 0.5 * c0 + e0 / 12.0;
    out[iv + 1] = v1 + 0.5 * c1 + e1 / 12.0;
    out[iv + 2] = v2 + 0.5 * c2 + e2 / 12.0;
    out[iv + 3] = w0 + 0.5 * c3 + e3 / 12.0;
    out[iv + 4] = w1 + 0.5 * c4 + e4 / 12.0;
    out[iv + 5] = w2 + 0.5 * c5 + e5 / 12.0;
  }
  enum : int { ACTS = 1, CONTACT = 2, JOINT_LIMITS = 1, JOINT_DAMPING = 2, JOINT_COULOMB = 4 };

  /// mic_pin.sim.kernels.object_forces_packed without springs, operation by operation: the generalised force of a
  /// dynamics evaluation at (q, v) from `base` (the held torque): the joints' limit and friction torques, the walls'
  /// penalty contacts on the object's points. Returns the pointer to the force (tau, or base when nothing acts).
  struct ForceKernel
  {
    int iq = 0, iv = 0, flags = 0, nv = 0;
    bool planar = false;
    double h = 0.0;
    std::vector<double> walls, points, limits, damping, coulomb;  // row-major (W, 11), (K, 3), (L, 6), (nv), (F, 3)
    std::vector<double> out;  // the kernel's output (mic_pin.sim.kernels.OUT_*: pose, twist, contact, points)
    Vec tau, base2;
    int last_flags = 0;  // ACTS | CONTACT of the last call

    ForceKernel() = default;

    explicit ForceKernel(const std::vector<double> & cfg, int nv_model)
    {
      if (cfg.size() < 10)
        throw std::invalid_argument("the force settings are too short");
      iq = (int)cfg[0];
      iv = (int)cfg[1];
      planar = cfg[2] != 0.0;
      h = cfg[3];
      flags = (int)cfg[4];
      const std::size_t n_s = (std::size_t)cfg[5], n_w = (std::size_t)cfg[6], n_p = (std::size_t)cfg[7];
      const std::size_t n_l = (std::size_t)cfg[8];
      nv = (int)cfg[9];
      if (n_s != 0)
        throw std::invalid_argument("the native plant step has no springs (compliant grasps)");
      if (nv != nv_model)
        throw std::invalid_argument("the force settings are for another model (nv)");
      std::size_t o = 10;
      auto take = [&](std::size_t n, std::vector<double> & dst) {
        if (o + n > cfg.size())
          throw std::invalid_argument("the force settings are too short");
        dst.assign(cfg.begin() + (long)o, cfg.begin() + (long)(o + n));
        o += n;
      };
      take(11 * n_w, walls);
      take(3 * n_p, points);
      take(6 * n_l, limits);
      take((std::size_t)nv, damping);
      if ((cfg.size() - o) % 3)
        throw std::invalid_argument("the force settings' friction rows are not triples");
      take(cfg.size() - o, coulomb);
      out.assign(30 + 3 * n_p, 0.0);
      tau.setZero(nv);
      base2.setZero(nv);
    }

    const double * operator()(const double * q, const double * v, const double * base_in)
    {
      const double * base = base_in;
      double * t = tau.data();
      if (flags)
      {
        for (int j = 0; j < nv; ++j)
          t[j] = base[j];
        if (flags & JOINT_LIMITS)
          for (std::size_t r = 0; r < limits.size() / 6; ++r)
          {
            const double * L = &limits[6 * r];
            const double xj = q[(int)L[0]], lo = L[2], up = L[3];
            const int jv = (int)L[1];
            if (xj > up)
            {
              const double e = L[4] * (xj - up) + L[5] * v[jv];
              t[jv] -= e > 0.0 ? e : 0.0;
            }
            else if (xj < lo)
            {
              const double e = L[4] * (lo - xj) - L[5] * v[jv];
              t[jv] += e > 0.0 ? e : 0.0;
            }
          }
        if (flags & JOINT_DAMPING)
        {
          for (int j = 0; j < nv; ++j)
            t[j] = t[j] - damping[(std::size_t)j] * v[j];
          if (flags & JOINT_COULOMB)
            for (std::size_t r = 0; r < coulomb.size() / 3; ++r)
            {
              const double * C = &coulomb[3 * r];
              const int jv = (int)C[0];
              const double xd = v[jv];
              t[jv] -= C[1] * xd / std::sqrt(xd * xd + C[2]);
            }
        }
        std::copy(t, t + nv, base2.data());
        base = base2.data();
      }
      double R00, R01, R02, R10, R11, R12, R20, R21, R22, ox, oy, oz, vx, vy, vz, wx, wy, wz;
      if (planar)
      {
        const double x = q[iq], y = q[iq + 1], cth = q[iq + 2], sth = q[iq + 3];
        R00 = cth; R01 = -sth; R02 = 0.0; R10 = sth; R11 = cth; R12 = 0.0; R20 = 0.0; R21 = 0.0; R22 = 1.0;
        ox = x; oy = y; oz = h;
        const double ux = v[iv], uy = v[iv + 1], w = v[iv + 2];
        vx = cth * ux + -sth * uy; vy = sth * ux + cth * uy; vz = 0.0; wx = 0.0; wy = 0.0; wz = w;
      }
      else
      {
        ox = q[iq]; oy = q[iq + 1]; oz = q[iq + 2];
        const double qx = q[iq + 3], qy = q[iq + 4], qz = q[iq + 5], qw = q[iq + 6];
        const double tx = 2.0 * qx, ty = 2.0 * qy, tz = 2.0 * qz;
        const double twx = tx * qw, twy = ty * qw, twz = tz * qw;
        const double txx = tx * qx, txy = ty * qx, txz = tz * qx;
        const double tyy = ty * qy, tyz = tz * qy, tzz = tz * qz;
        R00 = 1.0 - (tyy + tzz); R01 = txy - twz; R02 = txz + twy;
        R10 = txy + twz; R11 = 1.0 - (txx + tzz); R12 = tyz - twx;
        R20 = txz - twy; R21 = tyz + twx; R22 = 1.0 - (txx + tyy);
        const double bx = v[iv], by = v[iv + 1], bz = v[iv + 2], cx = v[iv + 3], cy = v[iv + 4], cz = v[iv + 5];
        vx = R00 * bx + R01 * by + R02 * bz;
        vy = R10 * bx + R11 * by + R12 * bz;
        vz = R20 * bx + R21 * by + R22 * bz;
        wx = R00 * cx + R01 * cy + R02 * cz;
        wy = R10 * cx + R11 * cy + R12 * cz;
        wz = R20 * cx + R21 * cy + R22 * cz;
      }
      // contact point i in world axes from the CoM: R p_i (the kernel's products, in its order)
      auto rotate = [&](std::size_t i, double & r0, double & r1, double & r2) {
        const double a = points[3 * i], bb = points[3 * i + 1], c = points[3 * i + 2];
        r0 = R00 * a + R01 * bb + R02 * c;
        r1 = R10 * a + R11 * bb + R12 * c;
        r2 = R20 * a + R21 * bb + R22 * c;
      };
      double * o = out.data();
      o[6] = R00; o[7] = R01; o[8] = R02; o[9] = R10; o[10] = R11; o[11] = R12; o[12] = R20; o[13] = R21; o[14] = R22;
      o[15] = ox; o[16] = oy; o[17] = oz;
      o[18] = vx; o[19] = vy; o[20] = vz; o[21] = wx; o[22] = wy; o[23] = wz;
      double fx = 0.0, fy = 0.0, fz = 0.0, nx = 0.0, ny = 0.0, nz = 0.0;
      int fl = 0;
      const std::size_t n_points = points.size() / 3, po = 30;
      double s0 = 0.0, s1 = 0.0, s2 = 0.0, c0 = 0.0, c1 = 0.0, c2 = 0.0;
      bool have_r = false;
      for (std::size_t j = 0; j < walls.size() / 11; ++j)
      {
        const double * W = &walls[11 * j];
        const double wpx = W[0], wpy = W[1], wpz = W[2], wnx = W[3], wny = W[4], wnz = W[5];
        const double reach = W[6], kw = W[7], bw = W[8], mu = W[9], eps2 = W[10];
        if ((wpx - ox) * wnx + (wpy - oy) * wny + (wpz - oz) * wnz + reach <= 0.0)
          continue;
        double deepest = -std::numeric_limits<double>::infinity();
        for (std::size_t i = 0; i < n_points; ++i)
        {
          double r0, r1, r2;
          rotate(i, r0, r1, r2);
          const double d = (wpx - (r0 + ox)) * wnx + (wpy - (r1 + oy)) * wny + (wpz - (r2 + oz)) * wnz;
          deepest = d > deepest ? d : deepest;  // (Python's max(deepest, d))
        }
        if (!(deepest > 0.0))
          continue;
        if (!(fl & CONTACT))
        {
          fl |= CONTACT;
          for (std::size_t i = 0; i < 3 * n_points; ++i)
            o[po + i] = 0.0;
        }
        for (std::size_t i = 0; i < n_points; ++i)
        {
          double r0, r1, r2;
          rotate(i, r0, r1, r2);
          const double d = (wpx - (r0 + ox)) * wnx + (wpy - (r1 + oy)) * wny + (wpz - (r2 + oz)) * wnz;
          if (d <= 0.0)
            continue;
          const double p0 = vx + (r1 * -wz + r2 * wy);
          const double p1 = vy + (r0 * wz + r2 * -wx);
          const double p2 = vz + (r0 * -wy + r1 * wx);
          const double vn = p0 * wnx + p1 * wny + p2 * wnz;
          const double fn = kw * d - bw * vn;
          if (fn <= 0.0)
            continue;
          double a0 = fn * wnx, a1 = fn * wny, a2 = fn * wnz;
          if (mu > 0.0)
          {
            const double e0 = p0 - vn * wnx, e1 = p1 - vn * wny, e2 = p2 - vn * wnz;
            const double g = mu * fn / std::sqrt(e0 * e0 + e1 * e1 + e2 * e2 + eps2);
            a0 = a0 - g * e0;
            a1 = a1 - g * e1;
            a2 = a2 - g * e2;
          }
          const std::size_t k = po + 3 * i;
          o[k] += a0;
          o[k + 1] += a1;
          o[k + 2] += a2;
        }
        have_r = true;
      }
      if (have_r)
      {
        double m01 = 0.0, m02 = 0.0, m10 = 0.0, m12 = 0.0, m20 = 0.0, m21 = 0.0;
        for (std::size_t i = 0; i < n_points; ++i)
        {
          double r0, r1, r2;
          rotate(i, r0, r1, r2);
          const std::size_t k = po + 3 * i;
          const double F0 = o[k], F1 = o[k + 1], F2 = o[k + 2];
          s0 += F0;
          s1 += F1;
          s2 += F2;
          m01 += r0 * F1;
          m02 += r0 * F2;
          m10 += r1 * F0;
          m12 += r1 * F2;
          m20 += r2 * F0;
          m21 += r2 * F1;
        }
        c0 = m12 - m21;
        c1 = m20 - m02;
        c2 = m01 - m10;
        o[24] = s0; o[25] = s1; o[26] = s2; o[27] = c0; o[28] = c1; o[29] = c2;
        fx = fx + s0; fy = fy + s1; fz = fz + s2; nx = nx + c0; ny = ny + c1; nz = nz + c2;
      }
      if (!(fx == 0.0 && fy == 0.0 && fz == 0.0 && nx == 0.0 && ny == 0.0 && nz == 0.0))
        fl |= ACTS;
      double w6[6];
      const int n_obj = planar ? 3 : 6;
      if (planar)
      {
        w6[0] = R00 * fx + R10 * fy;
        w6[1] = R01 * fx + R11 * fy;
        w6[2] = nz;
      }
      else
      {
        w6[0] = R00 * fx + R10 * fy + R20 * fz;
        w6[1] = R01 * fx + R11 * fy + R21 * fz;
        w6[2] = R02 * fx + R12 * fy + R22 * fz;
        w6[3] = R00 * nx + R10 * ny + R20 * nz;
        w6[4] = R01 * nx + R11 * ny + R21 * nz;
        w6[5] = R02 * nx + R12 * ny + R22 * nz;
      }
      for (int k = 0; k < n_obj; ++k)
        o[k] = w6[k];
      if (fl & ACTS)
      {
        for (int j = 0; j < nv; ++j)
          t[j] = base[j];
        for (int k = 0; k < n_obj; ++k)
          t[iv + k] += w6[k];
      }
      last_flags = fl;
      return (fl & ACTS || flags) ? t : base_in;
    }
  };

  /// mic_pin.sim.kernels.constraint_wrenches, operation by operation: the constraints' wrenches on the object,
  /// world-aligned at the EE origin, from the multipliers and placement errors; returns the largest residuals.
  std::pair<double, double> constraint_wrenches(
    const double * lam, const double * R_o, const std::vector<std::array<double, 9>> & grot,
    const std::vector<bool> & rotated, const std::vector<bool> & six, const std::vector<int> & rows,
    const double * err, double * out)
  {
    double pos = 0.0, rot = 0.0;
    for (std::size_t c = 0; c < rows.size(); ++c)
    {
      const double a00 = R_o[0], a01 = R_o[1], a02 = R_o[2], a10 = R_o[3], a11 = R_o[4], a12 = R_o[5];
      const double a20 = R_o[6], a21 = R_o[7], a22 = R_o[8];
      double R00, R01, R02, R10, R11, R12, R20, R21, R22;
      if (rotated[c])
      {
        const auto & b = grot[c];
        R00 = a00 * b[0] + a01 * b[3] + a02 * b[6];
        R01 = a00 * b[1] + a01 * b[4] + a02 * b[7];
        R02 = a00 * b[2] + a01 * b[5] + a02 * b[8];
        R10 = a10 * b[0] + a11 * b[3] + a12 * b[6];
        R11 = a10 * b[1] + a11 * b[4] + a12 * b[7];
        R12 = a10 * b[2] + a11 * b[5] + a12 * b[8];
        R20 = a20 * b[0] + a21 * b[3] + a22 * b[6];
        R21 = a20 * b[1] + a21 * b[4] + a22 * b[7];
        R22 = a20 * b[2] + a21 * b[5] + a22 * b[8];
      }
      else
      {
        R00 = a00; R01 = a01; R02 = a02; R10 = a10; R11 = a11; R12 = a12; R20 = a20; R21 = a21; R22 = a22;
      }
      const int row = rows[c];
      const double l0 = lam[row], l1 = lam[row + 1], l2 = lam[row + 2];
      const double f0 = R00 * l0 + R01 * l1 + R02 * l2;
      const double f1 = R10 * l0 + R11 * l1 + R12 * l2;
      const double f2 = R20 * l0 + R21 * l1 + R22 * l2;
      const double * e = err + 6 * c;
      const double e0 = e[0], e1 = e[1], e2 = e[2], e3 = e[3], e4 = e[4], e5 = e[5];
      const double dx = R00 * e0 + R01 * e1 + R02 * e2;
      const double dy = R10 * e0 + R11 * e1 + R12 * e2;
      const double dz = R20 * e0 + R21 * e1 + R22 * e2;
      const double x = std::sqrt(dx * dx + dy * dy + dz * dz);
      if (x > pos)
        pos = x;
      double n0 = dy * f2 - dz * f1, n1 = dz * f0 - dx * f2, n2 = dx * f1 - dy * f0;
      if (six[c])
      {
        const double l3 = lam[row + 3], l4 = lam[row + 4], l5 = lam[row + 5];
        n0 += R00 * l3 + R01 * l4 + R02 * l5;
        n1 += R10 * l3 + R11 * l4 + R12 * l5;
        n2 += R20 * l3 + R21 * l4 + R22 * l5;
        const double y = std::sqrt(e3 * e3 + e4 * e4 + e5 * e5);
        if (y > rot)
          rot = y;
      }
      double * o = out + 6 * c;
      o[0] = f0; o[1] = f1; o[2] = f2; o[3] = n0; o[4] = n1; o[5] = n2;
    }
    return {pos, rot};
  }
} // namespace

class PlantStep
{
public:
  PlantStep(
    const std::string & archive,
    const std::vector<ConstraintSpec> & constraints,
    double accuracy,
    double mu,
    int max_iter,
    double dt,
    int integrator,
    int iv,
    bool planar,
    const std::vector<double> & force_settings,
    const std::vector<std::array<double, 9>> & grasp_rotations,
    const std::vector<bool> & rotated,
    const std::vector<bool> & six_d,
    const std::vector<int> & rows)
  : prox_(accuracy, mu, max_iter)
  , grot_(grasp_rotations)
  , rotated_(rotated)
  , six_(six_d)
  , rows_(rows)
  , dt_(dt)
  , integrator_(integrator)
  , iv_(iv)
  , planar_(planar)
  {
    model_ = mic_pin_native::parsed_model(archive);
    data_ = Data(model_);
    if (integrator != 2 && integrator != 4)
      throw std::invalid_argument("integrator must be 2 (rk2) or 4 (rk4)");
    if (constraints.empty())
      throw std::invalid_argument("the native plant step needs at least one constraint (a rigid or pivot grasp)");
    const int njv = (int)model_.njoints;
    if (iv < 0 || iv + (planar ? 3 : 6) > model_.nv)
      throw std::invalid_argument("the object's velocity index is out of range");
    for (const auto & c : constraints)
    {
      const long j1 = std::get<1>(c), j2 = std::get<3>(c);
      if (j1 < 0 || j1 >= njv || j2 < 0 || j2 >= njv)
        throw std::invalid_argument("constraint joint id out of range");
      pinocchio::RigidConstraintModel cm(
        std::get<0>(c) ? pinocchio::CONTACT_6D : pinocchio::CONTACT_3D, model_, (pinocchio::JointIndex)j1,
        se3(std::get<2>(c)), (pinocchio::JointIndex)j2, se3(std::get<4>(c)), pinocchio::LOCAL);
      cm.baumgarte_corrector_parameters().Kp = std::get<5>(c);
      cm.baumgarte_corrector_parameters().Kd = std::get<6>(c);
      cmodels_.push_back(cm);
      cdatas_.push_back(pinocchio::RigidConstraintData(cm));
    }
    pinocchio::initConstraintDynamics(model_, data_, cmodels_, cdatas_);
    const int nv = model_.nv;
    force_ = ForceKernel(force_settings, nv);
    const std::size_t nc = cmodels_.size();
    if (grot_.size() != nc || rotated_.size() != nc || six_.size() != nc || rows_.size() != nc)
      throw std::invalid_argument("one grasp rotation, rotated flag, 6-D flag and row per constraint");
    for (std::size_t c = 0; c < nc; ++c)
      if (rows_[c] < 0 || rows_[c] + (six_[c] ? 6 : 3) > (int)data_.lambda_c.size())
        throw std::invalid_argument("a constraint's rows are out of range");
    for (Vec * w : {&a0_, &a2_, &a3_, &a4_, &th_, &d2_, &d3_, &d4_, &dq_})
      w->setZero(nv);
    qs_.setZero(model_.nq);
    lam_ = DArray((py::ssize_t)data_.lambda_c.size());
    err_ = DArray({(py::ssize_t)cmodels_.size(), (py::ssize_t)6});
    wr_ = DArray({(py::ssize_t)cmodels_.size(), (py::ssize_t)6});
    std::fill(lam_.mutable_data(), lam_.mutable_data() + lam_.size(), 0.0);
    std::fill(err_.mutable_data(), err_.mutable_data() + err_.size(), 0.0);
    std::fill(wr_.mutable_data(), wr_.mutable_data() + wr_.size(), 0.0);
    tick_q_.setZero(model_.nq);
    tick_v_.setZero(nv);
    zeros_.setZero(nv);
  }

  /// The control tick at (q, v): the interaction (the force kernel from zero), the constrained dynamics under
  /// tau_base + its generalised force, the sensed constraint wrenches (wrenches(): (C, 6)). Returns (tau_ext, R, p,
  /// twist, contact, points, dv/dt, position residual [m], rotation residual [rad]): the force kernel's generalised
  /// force, the object rotation (9 floats, row-major) and CoM position (3 floats), its world-aligned twist, and
  /// the contact wrench and point forces (None when no wall could act), all fresh; lambda_c() and
  /// placement_errors() then hold the multipliers and placement errors, and a step from (q, v) re-solves.
  py::tuple tick(py::handle q_in, py::handle v_in, py::handle base_in)
  {
    const int nq = model_.nq, nv = model_.nv;
    const double * q = vec_in(q_in, nq, "q");
    const double * v = vec_in(v_in, nv, "v");
    const double * tb = vec_in(base_in, nv, "tau_base");
    const double * f = force_(q, v, zeros_.data());
    DArray ext(nv), tau(nv);
    double * e = ext.mutable_data();
    double * t = tau.mutable_data();
    for (int j = 0; j < nv; ++j)
    {
      e[j] = f[j];
      t[j] = tb[j] + e[j];  // (numpy's tau_base + tau_ext)
    }
    const double * o = force_.out.data();
    py::tuple R(9), P(3);
    for (int k = 0; k < 9; ++k)
      R[(std::size_t)k] = py::float_(o[6 + k]);
    for (int k = 0; k < 3; ++k)
      P[(std::size_t)k] = py::float_(o[15 + k]);
    DArray twist(6);
    std::copy(o + 18, o + 24, twist.mutable_data());
    py::object contact = py::none(), points = py::none();
    if (force_.last_flags & CONTACT)
    {
      const py::ssize_t K = (py::ssize_t)(force_.points.size() / 3);
      DArray c(6), pts({K, (py::ssize_t)3});
      std::copy(o + 24, o + 30, c.mutable_data());
      std::copy(o + 30, o + 30 + 3 * K, pts.mutable_data());
      contact = c;
      points = pts;
    }
    double R_o[9];
    std::copy(o + 6, o + 15, R_o);
    Vec a(nv);
    cdyn(q, v, t, a);
    DArray acc(nv);
    std::copy(a.data(), a.data() + nv, acc.mutable_data());
    std::copy(data_.lambda_c.data(), data_.lambda_c.data() + data_.lambda_c.size(), lam_.mutable_data());
    double * pe = err_.mutable_data();
    for (std::size_t c = 0; c < cdatas_.size(); ++c)
    {
      const auto ev = cdatas_[c].contact_placement_error.toVector();
      for (int k = 0; k < 6; ++k)
        pe[6 * c + (std::size_t)k] = ev[k];
    }
    std::copy(q, q + nq, tick_q_.data());
    std::copy(v, v + nv, tick_v_.data());
    factorised_ = true;  // (cdyn cleared it: set after)
    const auto res = constraint_wrenches(lam_.data(), R_o, grot_, rotated_, six_, rows_, err_.data(), wr_.mutable_data());
    return py::make_tuple(ext, R, P, twist, contact, points, acc, res.first, res.second);
  }

  /// dv/dt under tau at (q, v), into a_ (the plant's constrained dynamics); the multipliers in data_.lambda_c.
  void cdyn(const double * q, const double * v, const double * tau, Vec & a)
  {
    factorised_ = false;
    a = pinocchio::constraintDynamics(
      model_, data_, CMap(q, model_.nq), CMap(v, model_.nv), CMap(tau, model_.nv), cmodels_, cdatas_, prox_);
  }

  /// The stage at (theta, v_s) from q: q_s = integrate(q, theta) and dv/dt under the force at (q_s, v_s), into a.
  void stage(const double * q, const Vec & theta, const double * vs, const double * held, Vec & a)
  {
    const int nq = model_.nq;
    Map qsm(qs_.data(), nq);
    pinocchio::integrate(model_, CMap(q, nq), theta, qsm);
    cdyn(qs_.data(), vs, force_(qs_.data(), vs, held), a);
  }

  /// One step from (q, v) (rk2_step / rk4_step of mic_pin.sim.integrators); returns the new (q, v).
  ///
  /// a0: dv/dt at (q, v) when known, else None (computed under tau0). held: the held generalised force, to which
  /// each later stage adds the force kernel's joint and contact terms.
  py::tuple step(py::handle q_in, py::handle v_in, py::handle tau0, py::handle a0_in, py::handle held_in)
  {
    const int nq = model_.nq, nv = model_.nv;
    const double * q = vec_in(q_in, nq, "q");
    const double * v = vec_in(v_in, nv, "v");
    const double * held = vec_in(held_in, nv, "held");
    if (a0_in.is_none())
    {
      const double * t0 = vec_in(tau0, nv, "tau0");
      // (bytes, not values: -0.0 and 0.0 may not give the same doubles)
      if (factorised_ && !std::memcmp(q, tick_q_.data(), sizeof(double) * (std::size_t)nq)
          && !std::memcmp(v, tick_v_.data(), sizeof(double) * (std::size_t)nv))
        resolve(t0, a0_);
      else
        cdyn(q, v, t0, a0_);
      factorised_ = false;
    }
    else
    {
      const double * a = vec_in(a0_in, nv, "a0");
      std::copy(a, a + nv, a0_.data());
    }
    const double h = 0.5 * dt_, c = dt_ / 6.0;
    const double * a0 = a0_.data();
    DArray q_out(nq), v_out(nv);
    double * vn = v_out.mutable_data();
    Vec vstage(nv);
    // rk_first: theta = h v, v_s = v + h a0
    for (int j = 0; j < nv; ++j)
    {
      th_[j] = h * v[j];
      vstage[j] = v[j] + h * a0[j];
    }
    stage(q, th_, vstage.data(), held, a2_);
    if (integrator_ == 2)
    {
      // rk_next with hs = dt into (dq, v_out)
      dexp_inv(th_.data(), vstage.data(), nv, iv_, planar_, d2_.data());
      for (int j = 0; j < nv; ++j)
      {
        dq_[j] = dt_ * d2_[j];
        vn[j] = v[j] + dt_ * a2_[j];
      }
    }
    else
    {
      // rk_next(theta2, v2, v, a2, h) -> d2, theta3, v3
      dexp_inv(th_.data(), vstage.data(), nv, iv_, planar_, d2_.data());
      for (int j = 0; j < nv; ++j)
      {
        th_[j] = h * d2_[j];
        vstage[j] = v[j] + h * a2_[j];
      }
      stage(q, th_, vstage.data(), held, a3_);
      // rk_next(theta3, v3, v, a3, dt) -> d3, theta4, v4
      dexp_inv(th_.data(), vstage.data(), nv, iv_, planar_, d3_.data());
      for (int j = 0; j < nv; ++j)
      {
        th_[j] = dt_ * d3_[j];
        vstage[j] = v[j] + dt_ * a3_[j];
      }
      stage(q, th_, vstage.data(), held, a4_);
      // rk4_final
      dexp_inv(th_.data(), vstage.data(), nv, iv_, planar_, d4_.data());
      for (int i = 0; i < nv; ++i)
      {
        double x = d2_[i] * 2.0;
        x = x + v[i];
        x = x + d3_[i] * 2.0;
        x = x + d4_[i];
        dq_[i] = x * c;
        double y = a2_[i] * 2.0;
        y = y + a0[i];
        y = y + a3_[i] * 2.0;
        y = y + a4_[i];
        vn[i] = v[i] + y * c;
      }
    }
    Map qo(q_out.mutable_data(), nq);
    pinocchio::integrate(model_, CMap(q, nq), dq_, qo);
    return py::make_tuple(q_out, v_out);
  }

  /// The constrained dynamics at (q, v) under tau (a copy); data's multipliers follow (lambda_c()).
  DArray dynamics(py::handle q, py::handle v, py::handle tau)
  {
    const int nv = model_.nv;
    Vec a(nv);
    cdyn(vec_in(q, model_.nq, "q"), vec_in(v, nv, "v"), vec_in(tau, nv, "tau"), a);
    DArray out(nv);
    std::copy(a.data(), a.data() + nv, out.mutable_data());
    return out;
  }

  /// pinocchio::constraintDynamics' proximal loop for tau on the factorisation of the last call (same q, v), into a.
  void resolve(const double * tau_ptr, Vec & a)
  {
    const int nv = model_.nv;
    CMap tau(tau_ptr, nv);
    auto & chol = data_.constraint_chol;
    Eigen::VectorXd & pd = data_.primal_dual_contact_solution;
    const Eigen::VectorXd & rhs = data_.primal_rhs_contact;
    const double mu = prox_.mu;
    int it = 0;
    data_.lambda_c_prox.setZero();
    const Eigen::Index cs = chol.constraintDim();
    for (; it < prox_.max_iter;)
    {
      it++;
      pd.head(cs) = rhs + data_.lambda_c_prox * prox_.mu;
      pd.tail(nv) = tau - data_.nle;
      chol.solveInPlace(pd);
      chol.getDelassusOperatorCholeskyExpression().applyOnTheRight(pd.head(cs), data_.lambda_c);
      data_.lambda_c -= mu * pd.head(cs) + rhs.head(cs);
      prox_.absolute_residual = data_.lambda_c.template lpNorm<Eigen::Infinity>();
      prox_.relative_residual = (pd.head(cs) + data_.lambda_c_prox).template lpNorm<Eigen::Infinity>();
      data_.lambda_c_prox = -pd.head(cs);
      if (prox_.absolute_residual <= prox_.absolute_accuracy || prox_.relative_residual <= prox_.relative_accuracy)
        break;
    }
    prox_.iter = it;
    a = pd.tail(nv);
    data_.lambda_c = -pd.head(cs);
  }

  /// The tick's multipliers (data.lambda_c after tick()): a persistent array, rewritten by each tick.
  DArray lambda_c() const { return lam_; }

  /// The tick's contact_placement_error per constraint, (C, 6): a persistent array, rewritten by each tick.
  DArray placement_errors() const { return err_; }

  /// The tick's wrenches per constraint, (C, 6) (f, n) [N, N m]: a persistent array, rewritten by each tick.
  DArray wrenches() const { return wr_; }

  /// The force kernel alone at (q, v) from base (a copy; for tests).
  DArray force(py::handle q, py::handle v, py::handle base)
  {
    const int nv = model_.nv;
    const double * f = force_(vec_in(q, model_.nq, "q"), vec_in(v, nv, "v"), vec_in(base, nv, "base"));
    DArray out(nv);
    std::copy(f, f + nv, out.mutable_data());
    return out;
  }

  int iterations() const { return prox_.iter; }
  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }
  int integrator() const { return integrator_; }

private:
  Model model_;
  Data data_;
  std::vector<pinocchio::RigidConstraintModel> cmodels_;
  std::vector<pinocchio::RigidConstraintData> cdatas_;
  pinocchio::ProximalSettings prox_;
  double dt_;
  int integrator_, iv_;
  bool planar_;
  Vec a0_, a2_, a3_, a4_, th_, d2_, d3_, d4_, dq_;
  Vec qs_;  // a stage's configuration
  ForceKernel force_;
  std::vector<std::array<double, 9>> grot_;
  std::vector<bool> rotated_, six_;
  std::vector<int> rows_;
  DArray lam_, err_, wr_;  // the tick's multipliers, placement errors and wrenches
  Vec tick_q_, tick_v_;  // the tick's state
  Vec zeros_;
  bool factorised_ = false;  // data_ holds the tick's factorisation at (tick_q_, tick_v_)
};

PYBIND11_MODULE(_plant_step, m)
{
  m.doc() = "mic-pin native plant step: one RK2 / RK4 step of the closed-chain plant in one call";
  m.attr("pinocchio_version") = PINOCCHIO_VERSION;
  py::class_<PlantStep>(m, "PlantStep")
    .def(
      py::init<
        const std::string &, const std::vector<ConstraintSpec> &, double, double, int, double, int, int, bool,
        const std::vector<double> &, const std::vector<std::array<double, 9>> &, const std::vector<bool> &,
        const std::vector<bool> &, const std::vector<int> &>(),
      py::arg("model"), py::arg("constraints"), py::arg("accuracy"), py::arg("mu"), py::arg("max_iter"),
      py::arg("dt"), py::arg("integrator"), py::arg("iv"), py::arg("planar"), py::arg("force_settings"),
      py::arg("grasp_rotations"), py::arg("rotated"), py::arg("six_d"), py::arg("rows"))
    .def("step", &PlantStep::step, py::arg("q"), py::arg("v"), py::arg("tau0"), py::arg("a0"), py::arg("held"))
    .def("force", &PlantStep::force, py::arg("q"), py::arg("v"), py::arg("base"))
    .def_property_readonly("wrenches", &PlantStep::wrenches)
    .def("dynamics", &PlantStep::dynamics, py::arg("q"), py::arg("v"), py::arg("tau"))
    .def("tick", &PlantStep::tick, py::arg("q"), py::arg("v"), py::arg("tau_base"))
    .def_property_readonly("lambda_c", &PlantStep::lambda_c)
    .def_property_readonly("placement_errors", &PlantStep::placement_errors)
    .def_property_readonly("iterations", &PlantStep::iterations)
    .def_property_readonly("nq", &PlantStep::nq)
    .def_property_readonly("nv", &PlantStep::nv)
    .def_property_readonly("integrator", &PlantStep::integrator);
}
