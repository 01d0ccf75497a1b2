"""Software-in-the-loop: the simulated plant behind the firmware's integer interface.

``hamrgen.plant.rig.RobotPlant`` is the batched plant (DAC counts in, ADC counts out, ground truth
for evaluation). The harness that closes the loop with compiled firmware builds on the
plant interface only, so any plant with the same ``reset``/``step``/``truth`` fits.
"""
