/* The machine's own 1 kHz floor, no Python, no ROS: a periodic loop on absolute
 * clock_nanosleep deadlines (what a real-time control thread does), printing the period
 * statistics as JSON. Compiled and run by bench_controller.py.
 *     gcc -O2 -o rt_floor rt_floor.c -lm && ./rt_floor SECONDS
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    double seconds = argc > 1 ? atof(argv[1]) : 10.0;
    long n = (long)(seconds * 1000.0);
    double *period = malloc(sizeof(double) * n), *jitter = malloc(sizeof(double) * n);
    struct timespec deadline, now;
    clock_gettime(CLOCK_MONOTONIC, &deadline);
    double prev = deadline.tv_sec + 1e-9 * deadline.tv_nsec, sum = 0.0, max = 0.0;
    long missed = 0;
    for (long i = 0; i < n; i++) {
        deadline.tv_nsec += 1000000;
        if (deadline.tv_nsec >= 1000000000) { deadline.tv_nsec -= 1000000000; deadline.tv_sec++; }
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, NULL);
        clock_gettime(CLOCK_MONOTONIC, &now);
        double t = now.tv_sec + 1e-9 * now.tv_nsec, p = t - prev;
        prev = t;
        period[i] = p;
        jitter[i] = fabs(p - 1e-3);
        sum += p;
        if (p > max) max = p;
        if (p > 1.5e-3) missed++;
    }
    qsort(jitter, n, sizeof(double), cmp);
    printf("{\"ticks\": %ld, \"period_mean_ms\": %.6f, \"period_p99_jitter_ms\": %.6f, "
           "\"period_max_ms\": %.3f, \"missed\": %ld, \"missed_fraction\": %.6f}\n",
           n, 1e3 * sum / n, 1e3 * jitter[(long)(0.99 * (n - 1))], 1e3 * max, missed,
           (double)missed / n);
    free(period);
    free(jitter);
    return 0;
}
