# Absorbed power per dense node (W), dense node ordering.
std_msgs/Header header
float64[] loads_w                 # dense
