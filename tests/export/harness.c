/* The C export driven by recorded measurements, for tests/export.rs.
 *
 * usage: harness MEASUREMENTS.csv REFERENCE.csv PREVIEW
 * MEASUREMENTS.csv: a header, then rows of MMNARX_N_MEASUREMENTS values in the export's order;
 * REFERENCE.csv: a header, then one reference value per row. Prints u(k), one per line, from
 * mmnarx_step_preview with the reference ahead (PREVIEW = 1) or mmnarx_step (PREVIEW = 0).
 */
#include <stdio.h>
#include <stdlib.h>

#include "mmnarx_controller.h"

#define MAX_ROWS 100000

static double measurements[MAX_ROWS][MMNARX_N_MEASUREMENTS];
static double reference[MAX_ROWS];
static char line[1 << 16];

int main(int argc, char **argv)
{
    FILE *fm, *fr;
    int rows = 0, refs = 0, k, j, preview;
    mmnarx_state s;
    if (argc != 4) {
        fprintf(stderr, "usage: harness MEASUREMENTS.csv REFERENCE.csv PREVIEW\n");
        return 2;
    }
    preview = atoi(argv[3]);
    fm = fopen(argv[1], "r");
    fr = fopen(argv[2], "r");
    if (!fm || !fr || !fgets(line, sizeof line, fm) || !fgets(line, sizeof line, fr)) {
        fprintf(stderr, "harness: cannot read %s or %s\n", argv[1], argv[2]);
        return 2;
    }
    while (rows < MAX_ROWS && fgets(line, sizeof line, fm)) {
        char *p = line;
        for (j = 0; j < MMNARX_N_MEASUREMENTS; j++) {
            measurements[rows][j] = strtod(p, &p);
            if (*p == ',') {
                p++;
            }
        }
        rows++;
    }
    while (refs < MAX_ROWS && fgets(line, sizeof line, fr)) {
        reference[refs++] = strtod(line, NULL);
    }
    mmnarx_init(&s);
    for (k = 0; k < rows && k < refs; k++) {
        double u = preview ? mmnarx_step_preview(&s, measurements[k], &reference[k], refs - k)
                           : mmnarx_step(&s, measurements[k], reference[k]);
        printf("%.17g\n", u);
    }
    return 0;
}
