"""fourwia_eval: evaluation off the car: the in-process closed loop, scoring, diagnosis runs and
grids, plots. Imports the simulator (fourwia_plant) and the onboard cores; nothing onboard
imports it."""
