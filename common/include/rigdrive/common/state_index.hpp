// The layout of the rig's state, shared by the plant model, the controllers, the estimator and
// the daemon: x = [q; q_dot] with the generalised coordinates q = [rho theta phi alpha] of the
// 4-DOF model (docs/model.md). Index x, x_r, e with Coord (positions) and Rate (velocities); index
// the 4-vectors of q, of the accelerations (xdd_r) and of the per-channel quantities with Coord.
#pragma once

namespace rigdrive::state {

enum Coord : int { kRho = 0, kTheta = 1, kPhi = 2, kAlpha = 3 };
enum Rate : int { kRhoDot = 4, kThetaDot = 5, kPhiDot = 6, kAlphaDot = 7 };

}  // namespace rigdrive::state
