/* Serialized (XCDR1, little endian) 1 kHz messages for the C paths: the reading of
 * sensor_msgs/JointState and geometry_msgs/WrenchStamped and the refilling of a
 * serialized command of fixed layout. The rules and layout are those of
 * lfd_ros/ros/cdr.py (4-byte encapsulation header, alignment counted from its end,
 * strings uint32 length with the NUL, sequences uint32 count, doubles 8-aligned), which
 * the tests hold this against. Header-only, no allocation. */
#ifndef LFD_CDR_H
#define LFD_CDR_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define LFD_CDR_MAX_JOINTS 7
#define LFD_CDR_NAME_MAX 64
#define LFD_CDR_MAX_NAMES 64   /* names searched for the configured joints */

typedef struct {
    const uint8_t *p;
    size_t n, off;
    int bad;
} lfd_cdr_in;

static inline int lfd_cdr_begin(lfd_cdr_in *c, const uint8_t *p, size_t n)
{
    c->p = p;
    c->n = n;
    c->off = 4;
    c->bad = !(n >= 4 && p[0] == 0 && (p[1] == 1 || p[1] == 3));   /* CDR_LE, PL_CDR_LE */
    return !c->bad;
}

static inline void lfd_cdr_align(lfd_cdr_in *c, size_t a)
{
    size_t rel = c->off - 4;
    c->off = 4 + (rel + a - 1) / a * a;
}

static inline uint32_t lfd_cdr_u32(lfd_cdr_in *c)
{
    lfd_cdr_align(c, 4);
    if (c->bad || c->off + 4 > c->n) {
        c->bad = 1;
        return 0;
    }
    uint32_t v;
    memcpy(&v, c->p + c->off, 4);
    c->off += 4;
    return v;
}

static inline double lfd_cdr_f64(lfd_cdr_in *c)
{
    lfd_cdr_align(c, 8);
    if (c->bad || c->off + 8 > c->n) {
        c->bad = 1;
        return NAN;
    }
    double v;
    memcpy(&v, c->p + c->off, 8);
    c->off += 8;
    return v;
}

/* A string: pointer to its bytes (without the NUL) and length, or NULL if malformed. */
static inline const char *lfd_cdr_str(lfd_cdr_in *c, uint32_t *len)
{
    uint32_t n = lfd_cdr_u32(c);
    if (c->bad || n == 0 || c->off + n > c->n || c->p[c->off + n - 1] != 0) {
        c->bad = 1;
        return NULL;
    }
    const char *s = (const char *)(c->p + c->off);
    c->off += n;
    *len = n - 1;
    return s;
}

/* Reading JointStates by joint name: the permutation is found again only when the name
 * bytes differ from the previous message's (one memcmp per message otherwise). */
typedef struct {
    int n;                                          /* configured joints */
    char names[LFD_CDR_MAX_JOINTS][LFD_CDR_NAME_MAX];
    int perm[LFD_CDR_MAX_JOINTS];                   /* message index of each joint */
    uint8_t last_names[1024];
    size_t last_names_len;                          /* 0: nothing learned */
} lfd_joint_reader;

enum {
    LFD_JS_OK = 0,
    LFD_JS_MALFORMED = 1,      /* not a JointState of this encoding */
    LFD_JS_MISSING_JOINT = 2,  /* a configured joint is not among the names */
    LFD_JS_LENGTHS = 3,        /* position / velocity not one value per name */
    LFD_JS_NONFINITE = 4,      /* NaN or inf in a configured joint's position or velocity */
};

/* A float64 sequence of `count` values: its first byte's offset into *start, the reader
 * past it; LFD_JS_LENGTHS for another count, LFD_JS_MALFORMED past the end. */
static inline int lfd_cdr_f64_seq(lfd_cdr_in *c, uint32_t count, size_t *start)
{
    uint32_t k = lfd_cdr_u32(c);
    if (c->bad)
        return LFD_JS_MALFORMED;
    lfd_cdr_align(c, 8);
    *start = c->off;
    if (k != count)
        return LFD_JS_LENGTHS;
    if (*start + 8 * (size_t)k > c->n)
        return LFD_JS_MALFORMED;
    c->off = *start + 8 * (size_t)k;
    return LFD_JS_OK;
}

static inline int lfd_joint_reader_init(lfd_joint_reader *r, const char *const *names, int n)
{
    if (n < 1 || n > LFD_CDR_MAX_JOINTS)
        return -1;
    r->n = n;
    for (int i = 0; i < n; i++) {
        size_t len = strlen(names[i]);
        if (len >= LFD_CDR_NAME_MAX)
            return -1;
        memcpy(r->names[i], names[i], len + 1);
    }
    r->last_names_len = 0;
    return 0;
}

/* q, dq [rad, rad/s] of the configured joints and the stamp (sec, nanosec) of a
 * serialized JointState; one of the LFD_JS_* codes. */
static inline int lfd_joint_reader_read(lfd_joint_reader *r, const uint8_t *buf, size_t size,
                                        int32_t *sec, uint32_t *nsec, double *q, double *dq)
{
    lfd_cdr_in c;
    if (!lfd_cdr_begin(&c, buf, size))
        return LFD_JS_MALFORMED;
    uint32_t s = lfd_cdr_u32(&c), ns = lfd_cdr_u32(&c), len;
    lfd_cdr_str(&c, &len);                          /* frame_id */
    uint32_t count = lfd_cdr_u32(&c);
    if (c.bad || count > 4096)
        return LFD_JS_MALFORMED;
    size_t names_start = c.off;
    const char *name_ptr[LFD_CDR_MAX_NAMES];
    uint32_t name_len[LFD_CDR_MAX_NAMES];
    for (uint32_t i = 0; i < count; i++) {
        const char *nm = lfd_cdr_str(&c, &len);
        if (c.bad)
            return LFD_JS_MALFORMED;
        if (i < LFD_CDR_MAX_NAMES) {
            name_ptr[i] = nm;
            name_len[i] = len;
        }
    }
    size_t names_len = c.off - names_start;
    int same = names_len == r->last_names_len && names_len <= sizeof(r->last_names) &&
               memcmp(buf + names_start, r->last_names, names_len) == 0;
    if (!same) {
        for (int j = 0; j < r->n; j++) {
            int found = -1;
            for (uint32_t i = 0; i < count && i < LFD_CDR_MAX_NAMES; i++)
                if (name_len[i] == strlen(r->names[j]) &&
                    memcmp(name_ptr[i], r->names[j], name_len[i]) == 0) {
                    found = (int)i;
                    break;
                }
            if (found < 0) {
                r->last_names_len = 0;
                return LFD_JS_MISSING_JOINT;
            }
            r->perm[j] = found;
        }
        if (names_len <= sizeof(r->last_names)) {
            memcpy(r->last_names, buf + names_start, names_len);
            r->last_names_len = names_len;
        } else {
            r->last_names_len = 0;
        }
    }
    size_t p0, v0;
    int rc = lfd_cdr_f64_seq(&c, count, &p0);
    if (rc == LFD_JS_OK)
        rc = lfd_cdr_f64_seq(&c, count, &v0);
    if (rc != LFD_JS_OK)
        return rc;
    int finite = 1;
    for (int j = 0; j < r->n; j++) {
        memcpy(&q[j], buf + p0 + 8 * (size_t)r->perm[j], 8);
        memcpy(&dq[j], buf + v0 + 8 * (size_t)r->perm[j], 8);
        finite &= isfinite(q[j]) && isfinite(dq[j]);
    }
    *sec = (int32_t)s;
    *nsec = ns;
    return finite ? LFD_JS_OK : LFD_JS_NONFINITE;
}

/* The stamp (sec, nanosec), frame_id and wrench (force, torque) of a serialized
 * WrenchStamped; 0, or -1 if malformed. */
static inline int lfd_read_wrench_stamped(const uint8_t *buf, size_t size, int32_t *sec,
                                          uint32_t *nsec, double *w)
{
    lfd_cdr_in c;
    if (!lfd_cdr_begin(&c, buf, size))
        return -1;
    uint32_t s = lfd_cdr_u32(&c), ns = lfd_cdr_u32(&c), len;
    lfd_cdr_str(&c, &len);
    for (int i = 0; i < 6; i++)
        w[i] = lfd_cdr_f64(&c);
    if (c.bad)
        return -1;
    *sec = (int32_t)s;
    *nsec = ns;
    return 0;
}

#endif
