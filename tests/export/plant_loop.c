/* The C export as the controller of a plant process, for tests/export.rs: the closed loop
 * `mmnarx control --plant-cmd` runs, with the exported step in place of the Rust controller.
 *
 * usage: plant_loop 'PLANT COMMAND' REFERENCE.csv
 * Runs the command with `sh -c`, reads its header (the measurement names) and its values at
 * k = 0, then for each reference value: u(k) from mmnarx_step_preview with the reference ahead,
 * printed on stdout (one per line), and sent to the plant (but the last), which answers with the
 * measurements at k + 1 (the line protocol of mmnarx::plants::protocol).
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include "mmnarx_controller.h"

#define MAX_ROWS 100000
#define MAX_SIGNALS 256

static double reference[MAX_ROWS];
static char line[1 << 16];

/* the fields of a comma-separated line, in place */
static int split(char *text, char **fields, int most)
{
    int n = 0;
    char *p = text;
    while (n < most) {
        char *end = strchr(p, ',');
        fields[n++] = p;
        if (!end) {
            break;
        }
        *end = '\0';
        p = end + 1;
    }
    p = fields[n - 1];
    p[strcspn(p, "\r\n")] = '\0';
    return n;
}

int main(int argc, char **argv)
{
    static const char *names[MMNARX_N_MEASUREMENTS] = MMNARX_MEASUREMENT_NAMES;
    char *fields[MAX_SIGNALS];
    int position[MMNARX_N_MEASUREMENTS];
    double measurements[MMNARX_N_MEASUREMENTS];
    int to_plant[2], from_plant[2], refs = 0, signals, i, j, k, status;
    FILE *fr, *in, *out;
    pid_t child;
    mmnarx_state s;
    if (argc != 3) {
        fprintf(stderr, "usage: plant_loop 'PLANT COMMAND' REFERENCE.csv\n");
        return 2;
    }
    fr = fopen(argv[2], "r");
    if (!fr || !fgets(line, sizeof line, fr)) {
        fprintf(stderr, "plant_loop: cannot read %s\n", argv[2]);
        return 2;
    }
    while (refs < MAX_ROWS && fgets(line, sizeof line, fr)) {
        reference[refs++] = strtod(line, NULL);
    }
    fclose(fr);
    if (pipe(to_plant) != 0 || pipe(from_plant) != 0) {
        perror("plant_loop: pipe");
        return 2;
    }
    child = fork();
    if (child < 0) {
        perror("plant_loop: fork");
        return 2;
    }
    if (child == 0) {
        dup2(to_plant[0], 0);
        dup2(from_plant[1], 1);
        close(to_plant[1]);
        close(from_plant[0]);
        execl("/bin/sh", "sh", "-c", argv[1], (char *)NULL);
        _exit(127);
    }
    close(to_plant[0]);
    close(from_plant[1]);
    in = fdopen(from_plant[0], "r");
    out = fdopen(to_plant[1], "w");
    if (!in || !out || !fgets(line, sizeof line, in)) {
        fprintf(stderr, "plant_loop: no header from the plant\n");
        return 2;
    }
    signals = split(line, fields, MAX_SIGNALS);
    for (i = 0; i < MMNARX_N_MEASUREMENTS; i++) {
        position[i] = -1;
        for (j = 0; j < signals; j++) {
            if (strcmp(fields[j], names[i]) == 0) {
                position[i] = j;
            }
        }
        if (position[i] < 0) {
            fprintf(stderr, "plant_loop: the plant does not measure %s\n", names[i]);
            return 2;
        }
    }
    mmnarx_init(&s);
    for (k = 0; k < refs; k++) {
        double u;
        if (!fgets(line, sizeof line, in) || split(line, fields, MAX_SIGNALS) != signals) {
            fprintf(stderr, "plant_loop: no measurements at k = %d\n", k);
            return 2;
        }
        for (i = 0; i < MMNARX_N_MEASUREMENTS; i++) {
            measurements[i] = strtod(fields[position[i]], NULL);
        }
        u = mmnarx_step_preview(&s, measurements, &reference[k], refs - k);
        printf("%.17g\n", u);
        if (k + 1 < refs) {
            fprintf(out, "%.17g\n", u);
            fflush(out);
        }
    }
    fclose(out);
    fclose(in);
    waitpid(child, &status, 0);
    return 0;
}
