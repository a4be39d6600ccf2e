/// One classic CAN frame, as the node and the motor-driver profiles exchange them.
#ifndef NAV_CAN_FRAME_H
#define NAV_CAN_FRAME_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/// One classic CAN frame.
typedef struct nav_can_frame {
    uint32_t id;     ///< 11-bit identifier
    uint8_t len;     ///< data length, 0..8
    uint8_t data[8];
} nav_can_frame_t;

#ifdef __cplusplus
}
#endif

#endif /* NAV_CAN_FRAME_H */
