"""Native C FMUs of the EPS blocks (FMI 2.0 and 3.0, Co-Simulation and Model Exchange); see build_native."""
