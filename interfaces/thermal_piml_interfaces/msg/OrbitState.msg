# Circular-orbit state of the spacecraft.
std_msgs/Header header
uint32 orbit_number
float64 beta_deg
float64 orbit_angle_deg
bool in_eclipse
