"""sim_lite: a fast re-implementation of the RCRS fire, water and civilian-health simulators."""
