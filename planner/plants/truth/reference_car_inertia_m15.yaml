# Truth car of the plant mismatch_inertia_m15: esm/data/vehicles/reference_car.yaml with the yaw inertia -15 %
# (yaw_inertia_kgm2: 1294.0 -> 1099.9); every other key as the reference car (a full copy: the vehicle loader
# has no 'base:'). Every key carries its unit in its name.
name: reference_car_inertia_m15
mass_kg: 1294.0
yaw_inertia_kgm2: 1099.9   # [kg m^2] yaw inertia -15 % of the reference car's 1294.0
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
