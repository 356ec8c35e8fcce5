"""fourwia_plant: the simulated vehicle side of the graph (vehicle, motors, sensors, driver,
scenarios, the in-process PlantSim) and plant_node. Nothing onboard imports this package."""
