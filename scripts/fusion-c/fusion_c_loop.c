/*
 * Times x-io Fusion's C AHRS update (FusionAhrsUpdate) over the committed BROAD fixture
 * slice, in laps of 1000 updates, and prints the best and the median lap per update in the
 * same words as mocap-fusion's `update_loop` example, so scripts/fusion-vs-c.sh can run the
 * two side by side. Fusion itself (MIT, x-io Technologies) is not in this repository: the
 * script fetches its source from PyPI (the `imufusion` sdist) and compiles it with this file.
 *
 * usage: fusion_c_loop SLICE.csv UPDATES
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "Fusion.h"

#define LAP 1000
#define MAX_ROWS 20000

typedef struct {
    double t_s;
    FusionVector gyroscope_dps, accelerometer_g, magnetometer_ut;
} Row;

static int compare_doubles(const void *a, const void *b) {
    const double x = *(const double *) a, y = *(const double *) b;
    return (x > y) - (x < y);
}

static double now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double) t.tv_sec * 1e9 + (double) t.tv_nsec;
}

/* One lap: `updates` updates from row `index` on, cycling through the slice. Not inlined,
 * so the timed loop is one function as in the Rust example. */
__attribute__((noinline)) static size_t run_c_loop(FusionAhrs *ahrs, const Row *rows, size_t count, size_t index, size_t updates) {
    for (size_t k = 0; k < updates; k++) {
        if (index == count) index = 0;
        FusionAhrsUpdate(ahrs, rows[index].gyroscope_dps, rows[index].accelerometer_g, rows[index].magnetometer_ut);
        index++;
    }
    return index;
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: fusion_c_loop SLICE.csv UPDATES\n");
        return 2;
    }
    const long updates = strtol(argv[2], NULL, 10);
    FILE *file = fopen(argv[1], "r");
    if (file == NULL || updates <= 0) {
        fprintf(stderr, "%s: cannot read (or UPDATES is not a positive number)\n", argv[1]);
        return 2;
    }
    static Row rows[MAX_ROWS];
    size_t count = 0;
    char line[1024];
    if (fgets(line, sizeof line, file) == NULL) return 2; /* header */
    const float rad_to_deg = 57.29577951308232f, g = 9.81f;
    while (count < MAX_ROWS && fgets(line, sizeof line, file) != NULL) {
        double c[10];
        if (sscanf(line, "%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &c[0], &c[1], &c[2], &c[3], &c[4], &c[5], &c[6], &c[7], &c[8], &c[9]) != 10) continue;
        Row *r = &rows[count++];
        r->t_s = c[0];
        r->gyroscope_dps = (FusionVector) {.axis = {(float) c[1] * rad_to_deg, (float) c[2] * rad_to_deg, (float) c[3] * rad_to_deg}};
        r->accelerometer_g = (FusionVector) {.axis = {(float) c[4] / g, (float) c[5] / g, (float) c[6] / g}};
        r->magnetometer_ut = (FusionVector) {.axis = {(float) c[7], (float) c[8], (float) c[9]}};
    }
    fclose(file);
    if (count < 2) {
        fprintf(stderr, "%s: fewer than two rows\n", argv[1]);
        return 2;
    }
    FusionAhrs ahrs;
    FusionAhrsInitialise(&ahrs);
    /* Fusion's defaults (gain 0.5, NWU, 2000 °/s range, 10° rejections) at the slice's rate. */
    FusionAhrsSettings settings = fusionAhrsDefaultSettings;
    settings.sampleRate = (float) ((double) (count - 1) / (rows[count - 1].t_s - rows[0].t_s));
    FusionAhrsSetSettings(&ahrs, &settings);

    const size_t laps = ((size_t) updates + LAP - 1) / LAP;
    double *per_update = malloc(laps * sizeof *per_update);
    size_t index = 0, done = 0;
    for (size_t lap = 0; lap < laps; lap++) {
        const size_t n = (size_t) updates - done < LAP ? (size_t) updates - done : LAP;
        const double start = now_ns();
        index = run_c_loop(&ahrs, rows, count, index, n);
        per_update[lap] = (now_ns() - start) / (double) n;
        done += n;
    }
    const FusionQuaternion q = FusionAhrsGetQuaternion(&ahrs);
    qsort(per_update, laps, sizeof *per_update, compare_doubles);
    printf("%zu laps of about %d: best %.1f ns, median %.1f ns per update (q.w %.3f)\n", laps, LAP, per_update[0], per_update[laps / 2], q.element.w);
    free(per_update);
    return 0;
}
