# Truth car of the plant mismatch_mass_p10: esm/data/vehicles/reference_car.yaml with the mass +10 %
# (mass_kg: 1294.0 -> 1423.4); every other key as the reference car (a full copy: the vehicle loader
# has no 'base:'). Every key carries its unit in its name.
name: reference_car_mass_p10
mass_kg: 1423.4   # [kg] mass +10 % of the reference car's 1294.0
yaw_inertia_kgm2: 1294.0
lf_m: 1.283              # CoG to front axle
lr_m: 1.307              # CoG to rear axle
cog_height_m: 0.589
gravity_mps2: 9.81
length_m: 4.5            # footprint, centred on the CoG
width_m: 2.0
delta_max_rad: 0.6       # |delta| <= delta_max
lam_min: -0.5            # rear longitudinal slip, dimensionless
lam_max: 1.5
v_min_mps: 1.0           # the model has no drag: the top speed is part of the car
v_max_mps: 30.0
