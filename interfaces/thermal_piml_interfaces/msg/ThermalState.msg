# Estimated dense surface temperatures (kelvin) and per-surface summaries.
std_msgs/Header header
string model
string[] surface_names
int32[] nodalization
float64[] temperatures_k
float64[] surface_min_k
float64[] surface_max_k
float64[] surface_mean_k
