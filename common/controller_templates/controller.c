/* islandgp controller for MF */
/* compile without FMA contraction (-ffp-contract=off): the engine's arithmetic */
#ifdef __clang__
#pragma STDC FP_CONTRACT OFF
#endif
#include <math.h>
#include "controller.h"

static const int CODE[1] = {101};
static const int ENDS[1] = {1};
static const double SENSOR_ANGLES[12] = {0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0, 210.0, 240.0, 270.0, 300.0, 330.0};
static const double NEAR = 0.7;
static const double MEMORY_OFFSET = 1e-06;
static const double LARGEST = 100.0;
static const double RAD = 0.017453292519943295;
static const double SIN[8] = {-0.16666666666666666, 0.008333333333333333, -0.0001984126984126984, 2.7557319223985893e-06, -2.505210838544172e-08, 1.6059043836821613e-10, -7.647163731819816e-13, 2.8114572543455206e-15};
static const double COS[8] = {-0.5, 0.041666666666666664, -0.001388888888888889, 2.48015873015873e-05, -2.755731922398589e-07, 2.08767569878681e-09, -1.1470745597729725e-11, 4.779477332387385e-14};
static const double TABLE[12][2] = {{1.0, 0.0}, {0.8660254037844386, 0.5}, {0.5, 0.8660254037844386}, {0.0, 1.0}, {-0.5, 0.8660254037844386}, {-0.8660254037844386, 0.5}, {-1.0, 0.0}, {-0.8660254037844386, -0.5}, {-0.5, -0.8660254037844386}, {0.0, -1.0}, {0.5, -0.8660254037844386}, {0.8660254037844386, -0.5}};
/* --- above: what each export writes; below: the controller --- */
#define SS 100
#define MF 101
#define MB 102
#define TL 103
#define TR 104
#define PROGN2 110
#define IFLTE 111
#define IMEM1 112
#define IMEM2 113

static double norm_angle(double a) {
    a = fmod(a, 360.0);
    if (a < 0.0) a = a + 360.0;
    if (a >= 360.0) a = 0.0;
    return a + 0.0;
}

static double poly_sin(double x) {
    double x2 = x * x, p = SIN[7];
    int k;
    for (k = 6; k >= 0; k--) p = p * x2 + SIN[k];
    return x + x * (x2 * p);
}

static double poly_cos(double x) {
    double x2 = x * x, p = COS[7];
    int k;
    for (k = 6; k >= 0; k--) p = p * x2 + COS[k];
    return 1.0 + x2 * p;
}

static void direction(double phi, double *dx, double *dy) {
    double r, x, c, s;
    int q;
    if (fmod(phi, 30.0) == 0.0) {
        int k = (int)(phi / 30.0);
        *dx = TABLE[k][0];
        *dy = TABLE[k][1];
        return;
    }
    r = fmod(phi, 90.0);
    q = (int)((phi - r) / 90.0);
    if (r <= 45.0) {
        x = r * RAD;
        c = poly_cos(x);
        s = poly_sin(x);
    } else {
        x = (90.0 - r) * RAD;
        c = poly_sin(x);
        s = poly_cos(x);
    }
    if (q == 0) { *dx = c; *dy = s; }
    else if (q == 1) { *dx = -s; *dy = c; }
    else if (q == 2) { *dx = -c; *dy = -s; }
    else { *dx = s; *dy = -c; }
}

static int cell_of(const islandgp_controller *c, double px, double py) {
    double i = floor((px - c->xmin) / ISLANDGP_CELL);
    double j = floor((py - c->ymin) / ISLANDGP_CELL);
    if (i < 0 || j < 0 || i >= c->ncols || j >= c->nrows) return -1;
    return (int)j * c->ncols + (int)i;
}

/* the IMEM1 cell of sensor k's reading, or -1 (no wall seen, or outside the grid) */
static int mark_of(const islandgp_controller *c, int k) {
    double t = c->readings[k], dx, dy, s;
    if (!(t < LARGEST)) return -1;
    direction(norm_angle(c->heading + SENSOR_ANGLES[k]), &dx, &dy);
    s = t - MEMORY_OFFSET;
    return cell_of(c, c->x + s * dx, c->y + s * dy);
}

void islandgp_controller_init(islandgp_controller *c, double xmin, double ymin, int ncols,
                              int nrows, unsigned char *wallmem, unsigned char *actmem) {
    int n;
    c->xmin = xmin;
    c->ymin = ymin;
    c->ncols = ncols;
    c->nrows = nrows;
    c->wallmem = wallmem;
    c->actmem = actmem;
    for (n = 0; n < ncols * nrows; n++) wallmem[n] = actmem[n] = 0;
    c->cur = c->sp = c->started = c->pending = c->acted = c->stopped = 0;
}

static int bit_of(int op) { return op == MF ? 1 : op == MB ? 2 : op == TL ? 4 : 8; }

static int run(islandgp_controller *c, double value, int descend) {
    int cur = c->cur, op = 0;
    for (;;) {
        if (descend) {
            for (;;) {
                op = CODE[cur];
                if (op == PROGN2 || op == IFLTE) {
                    c->st_node[c->sp] = cur;
                    c->st_phase[c->sp] = 0;
                    c->sp++;
                    cur++;
                } else if (op == IMEM1) {
                    int m = mark_of(c, 0);
                    cur = (m >= 0 && c->wallmem[m]) ? cur + 1 : ENDS[cur + 1];
                } else if (op == IMEM2) {
                    int h = cell_of(c, c->x, c->y);
                    int here = h >= 0 ? c->actmem[h] : 0;
                    cur = (here & bit_of(CODE[cur + 1])) ? cur + 2 : ENDS[cur + 2];
                } else {
                    break;
                }
            }
            if (op < SS) {
                value = c->readings[op];
            } else if (op == SS) {
                int k;
                value = c->readings[0];
                for (k = 1; k < ISLANDGP_SENSORS; k++)
                    if (c->readings[k] < value) value = c->readings[k];
            } else {
                int h = cell_of(c, c->x, c->y);
                if (h >= 0) c->actmem[h] |= (unsigned char)bit_of(op);
                c->acted = 1;
                c->pending = 1;
                c->cur = cur;
                return op - MF;
            }
        }
        descend = 1;
        if (c->sp == 0) {
            if (!c->acted) {
                c->stopped = 1;
                return ISLANDGP_STOP;
            }
            c->acted = 0;
            cur = 0;
            continue;
        }
        {
            int top = c->sp - 1, node = c->st_node[top];
            if (CODE[node] == PROGN2) {
                c->sp--;
                cur = ENDS[node + 1];
            } else if (c->st_phase[top] == 0) {
                c->st_phase[top] = 1;
                c->st_val[top] = value;
                cur = ENDS[node + 1];
            } else {
                int b = ENDS[ENDS[node + 1]];
                c->sp--;
                cur = c->st_val[top] <= value ? b : ENDS[b];
            }
        }
    }
}

int islandgp_controller_act(islandgp_controller *c, const double *readings, double x,
                            double y, double heading) {
    c->readings = readings;
    c->x = x;
    c->y = y;
    c->heading = heading;
    if (c->stopped) return ISLANDGP_STOP;
    if (c->pending) {
        int k;
        double value, a, b, f;
        c->pending = 0;
        for (k = 0; k < ISLANDGP_SENSORS; k++) {
            if (readings[k] <= NEAR) {
                int m = mark_of(c, k);
                if (m >= 0) c->wallmem[m] = 1;
            }
        }
        a = readings[ISLANDGP_SENSORS - 1];
        b = readings[0];
        f = readings[ISLANDGP_SENSORS > 1 ? 1 : 0];
        value = a;
        if (b < value) value = b;
        if (f < value) value = f;
        return run(c, value, 0);
    }
    c->started = 1;
    return run(c, 0.0, 1);
}

const char *islandgp_action_name(int action) {
    static const char *names[] = {"MF", "MB", "TL", "TR"};
    return action >= 0 && action < 4 ? names[action] : "STOP";
}
