/* A robot controller exported by islandgp: the program

   MF

   as a resumable stack machine. It assumes these world settings (islandgp's
   WorldSettings as JSON):

   {
     "budget": 600,
     "cell_size": 0.5,
     "memory_offset": 1e-06,
     "no_hit_reading": 100.0,
     "radius": 0.2,
     "robot": {
       "noise": {
         "sensor_absolute": 0.0,
         "sensor_relative": 0.0,
         "slip": 0.0,
         "step": 0.0,
         "turn": 0.0
       },
       "range": null,
       "sensors": [
         0.0,
         30.0,
         60.0,
         90.0,
         120.0,
         150.0,
         180.0,
         210.0,
         240.0,
         270.0,
         300.0,
         330.0
       ],
       "turn": 30.0
     },
     "sensor_count": 12,
     "step_length": 0.3,
     "trials": 1
   }
*/
#ifndef ISLANDGP_CONTROLLER_H
#define ISLANDGP_CONTROLLER_H

#define ISLANDGP_NODES 1
#define ISLANDGP_SENSORS 12
#define ISLANDGP_CELL 0.5
/* --- above: what each export writes; below: the controller --- */
#define ISLANDGP_MF 0
#define ISLANDGP_MB 1
#define ISLANDGP_TL 2
#define ISLANDGP_TR 3
#define ISLANDGP_STOP (-1)

typedef struct {
    double xmin, ymin;
    int ncols, nrows;
    unsigned char *wallmem; /* ncols * nrows cells, the caller's: the IMEM1 wall memory */
    unsigned char *actmem;  /* ncols * nrows cells, the caller's: the IMEM2 action memory */
    const double *readings;
    double x, y, heading;
    int cur, sp, started, pending, acted, stopped;
    int st_node[ISLANDGP_NODES + 1];
    signed char st_phase[ISLANDGP_NODES + 1];
    double st_val[ISLANDGP_NODES + 1];
} islandgp_controller;

/* Start afresh (a new room): the grid of the memories is laid from (xmin, ymin), ncols
   by nrows cells of ISLANDGP_CELL metres; wallmem and actmem are zeroed. */
void islandgp_controller_init(islandgp_controller *c, double xmin, double ymin, int ncols,
                              int nrows, unsigned char *wallmem, unsigned char *actmem);

/* The next action (ISLANDGP_MF, _MB, _TL, _TR), given ISLANDGP_SENSORS readings now (in
   the order of robot.sensors; the array must stay valid until the next call) and the
   pose now; ISLANDGP_STOP once a whole pass of the tree performs no action. */
int islandgp_controller_act(islandgp_controller *c, const double *readings, double x,
                            double y, double heading);

/* "MF", "MB", "TL", "TR" or "STOP" */
const char *islandgp_action_name(int action);

#endif
