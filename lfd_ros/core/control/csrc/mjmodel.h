/* The controller's robot model for the C tick: MuJoCo's C API on the controller's own
 * mjModel / mjData, compiled by Python from the same URDF text as the Pinocchio
 * RobotModel (lfd_ros.core.robot_model.build_urdf) and evaluated to the same quantities
 * (RobotModel.update: J, M, C dq + g, g, the TCP pose).
 *
 * Why MuJoCo and not Pinocchio from C++: both agree with the Pinocchio reference to
 * rounding (docs/realtime.md has the figures), but Pinocchio's C++ headers need Eigen and
 * urdfdom headers the wheels do not ship, a gigabyte and half a minute per compile, and a
 * C++ ABI tied to the pin version; MuJoCo is plain C. Nothing here includes mujoco.h: the
 * functions and mjData's arrays are handed over as addresses by Python (which loaded the
 * library and owns the model), so the extension does not depend on MuJoCo's struct
 * layouts and is not rebuilt per MuJoCo version. Only functions whose signatures are the
 * same across MuJoCo 3.x and 4.x are used (mj_mulM builds M, not mj_fullM). */
#ifndef LFD_MJMODEL_H
#define LFD_MJMODEL_H

#define LFD_MJ_NV 7

typedef void (*lfd_mj_stage)(const void *m, void *d);
typedef void (*lfd_mj_rne)(const void *m, void *d, int flg_acc, double *result);
typedef void (*lfd_mj_mul_m)(const void *m, const void *d, double *res, const double *vec);
typedef void (*lfd_mj_jac_body)(const void *m, const void *d, double *jacp, double *jacr,
                                int body);

typedef struct {
    const void *m;             /* mjModel* and mjData* (owned by Python) */
    void *d;
    lfd_mj_stage kinematics, com_pos, crb, com_vel;
    lfd_mj_rne rne;
    lfd_mj_mul_m mul_m;
    lfd_mj_jac_body jac_body;
    double *qpos, *qvel;       /* mjData's arrays (nq = nv = 7) */
    const double *xpos, *xmat; /* mjData's body poses (nbody x 3, nbody x 9) */
    int body;                  /* the TCP body */
} lfd_mjmodel;

/* Outputs of one update (row major), as RobotModel's arrays. */
typedef struct {
    double jacobian[6 * LFD_MJ_NV];   /* rows v, omega of the TCP, base axes */
    double mass_matrix[LFD_MJ_NV * LFD_MJ_NV];
    double nonlinear[LFD_MJ_NV];      /* C(q, dq) dq + g(q) [Nm] */
    double gravity[LFD_MJ_NV];        /* g(q) [Nm] */
    double tcp_position[3];           /* [m] */
    double tcp_quaternion[4];         /* (w, x, y, z), w >= 0 */
} lfd_model_terms;

/* The model at q [rad], dq [rad/s] into out. */
void lfd_mjmodel_update(lfd_mjmodel *mm, const double *q, const double *dq,
                        lfd_model_terms *out);

/* Unit quaternion (w >= 0) of the row-major rotation r (quaternion.from_matrix1). */
void lfd_quat_from_matrix(const double *r, double *q);

#endif
