/* See mjmodel.h. */
#include <math.h>
#include <string.h>

#include "mjmodel.h"

void lfd_quat_from_matrix(const double *r, double *q)
{
    double m00 = r[0], m01 = r[1], m02 = r[2], m10 = r[3], m11 = r[4], m12 = r[5];
    double m20 = r[6], m21 = r[7], m22 = r[8], tr = m00 + m11 + m22, s;
    if (tr >= m00 && tr >= m11 && tr >= m22) {
        s = 2.0 * sqrt(fmax(1.0 + tr, 0.0));
        q[0] = 0.25 * s; q[1] = (m21 - m12) / s; q[2] = (m02 - m20) / s; q[3] = (m10 - m01) / s;
    } else if (m00 >= m11 && m00 >= m22) {
        s = 2.0 * sqrt(fmax(1.0 + m00 - m11 - m22, 0.0));
        q[0] = (m21 - m12) / s; q[1] = 0.25 * s; q[2] = (m01 + m10) / s; q[3] = (m02 + m20) / s;
    } else if (m11 >= m22) {
        s = 2.0 * sqrt(fmax(1.0 + m11 - m00 - m22, 0.0));
        q[0] = (m02 - m20) / s; q[1] = (m01 + m10) / s; q[2] = 0.25 * s; q[3] = (m12 + m21) / s;
    } else {
        s = 2.0 * sqrt(fmax(1.0 + m22 - m00 - m11, 0.0));
        q[0] = (m10 - m01) / s; q[1] = (m02 + m20) / s; q[2] = (m12 + m21) / s; q[3] = 0.25 * s;
    }
    double n = 1.0 / sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (q[0] < 0.0)
        n = -n;
    for (int i = 0; i < 4; i++)
        q[i] *= n;
}

void lfd_mjmodel_update(lfd_mjmodel *mm, const double *q, const double *dq,
                        lfd_model_terms *out)
{
    const int n = LFD_MJ_NV;
    const void *m = mm->m;
    void *d = mm->d;
    memcpy(mm->qpos, q, n * sizeof(double));
    memset(mm->qvel, 0, n * sizeof(double));
    mm->kinematics(m, d);
    mm->com_pos(m, d);
    mm->crb(m, d);                            /* the joint-space inertia, sparse */
    double e[LFD_MJ_NV], col[LFD_MJ_NV];
    for (int j = 0; j < n; j++) {             /* M column by column */
        memset(e, 0, sizeof(e));
        e[j] = 1.0;
        mm->mul_m(m, d, col, e);
        for (int i = 0; i < n; i++)
            out->mass_matrix[i * n + j] = col[i];
    }
    mm->com_vel(m, d);                        /* qvel = 0: the bias is g alone */
    mm->rne(m, d, 0, out->gravity);
    memcpy(mm->qvel, dq, n * sizeof(double));
    mm->com_vel(m, d);
    mm->rne(m, d, 0, out->nonlinear);
    mm->jac_body(m, d, out->jacobian, out->jacobian + 3 * n, mm->body);
    memcpy(out->tcp_position, mm->xpos + 3 * mm->body, 3 * sizeof(double));
    lfd_quat_from_matrix(mm->xmat + 9 * mm->body, out->tcp_quaternion);
}
