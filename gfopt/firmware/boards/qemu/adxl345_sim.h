/* Simulated ADXL345 chips of the QEMU board (see adxl345_sim.c). */
#ifndef ADXL345_SIM_H
#define ADXL345_SIM_H

#include "adxl345.h"

#define ADXL345_SIM_CHIPS 4u

/* Bus 0 holds chips 0 (0x53) and 1 (0x1D), bus 1 chips 2 and 3. */
extern const adxl345_bus_t adxl345_sim_buses[2];
void adxl345_sim_init(void);
/* A new sample in every measuring chip (the chips' own sample clock). */
void adxl345_sim_tick(void);

#endif
