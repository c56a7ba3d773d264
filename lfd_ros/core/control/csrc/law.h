/* The compiled law tick of lfd_ros.core.control.law.HybridForceImpedanceLaw (one 1 kHz tick),
 * shared by the Python extension (_fastlaw.c: compute() and Workspace) and the C tick
 * thread of lfd_controller (lfd_ros/ros/_rtcontroller.c via tick.c). The slot orders
 * below are checked against law.py at import (_fastlaw.layout()). */
#ifndef LFD_LAW_H
#define LFD_LAW_H

#define NJ 7

/* Indices of the config-scalar array (HybridForceImpedanceLaw._cfg). */
enum {
    C_ZETA, C_CUTOFF, C_RATE, C_FRIC_EPS, C_FRIC_VEL_EPS, C_TANK_MAX, C_TANK_MIN, C_REG,
    C_CORIOLIS, C_GRAVITY, C_REFVEL, C_ACCFF, C_FRIC_APPROACH, C_FRIC_MODE, C_ANY_S,
    C_ANY_FRIC, C_N
};
/* Indices of the state-scalar array (HybridForceImpedanceLaw._sc). */
enum {
    S_TANK, S_FILTER_INIT, S_HAS_PREV, S_FREEZE, S_TANK_FRACTION, S_N_LIMITED, S_TANK_SCALED,
    S_FRAME_SCALE, S_N
};
enum { FRIC_TORQUE = 0, FRIC_VELOCITY = 1, FRIC_REFERENCE = 2, FRIC_BLEND = 3 };

/* Argument table: the position of every array (twist and accel may be NULL; sizes and
 * names in _fastlaw.c's ARGS). */
enum {
    A_CFG, A_SC, A_S, A_FDAMP, A_KP, A_KI, A_ILIM, A_THR, A_KN, A_DN, A_QN, A_LIM, A_FC, A_FV,
    A_ASPEED, A_DFLOOR, A_K, A_INT, A_FY, A_TAU_PREV, A_DAMPING, A_FRAME, A_FRAME_PREV,
    A_Q, A_DQ, A_JAC, A_MASS,
    A_NLE, A_GRAV, A_POS, A_QUAT, A_POS_D, A_QUAT_D, A_WD, A_KD, A_WM, A_TWIST, A_ACCEL, A_TAU,
    A_N
};

/* One tick on the arrays of the table ``tab``; returns 0 (torque in tab[A_TAU], limited,
 * state advanced) or 1 (not finite, or a factorisation failed: nothing limited; the
 * caller runs the reference's fallback). */
int lfd_law_tick(double **tab, double dt);

#endif
