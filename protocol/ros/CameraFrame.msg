# blurnav_msgs/msg/CameraFrame: one camera frame of a calibration log (blurnav calibrate BAG).
# Publish one per frame from the landmark detector; record it with `ros2 bag record`.
std_msgs/Header header    # the frame's time
float64 speed             # m/s, the camera footprint's speed over the floor (from odometry)
uint32 in_view            # landmarks the map places in the footprint at the true pose
float64[] range           # m, each detected landmark, robot frame
float64[] bearing         # rad
float64[] true_range      # m, the same landmarks from the true pose; empty without ground truth
float64[] true_bearing    # rad
