# Ice. Same source as asphalt.yaml: ice B=4, C=2, D=0.1, E=1.
name: ice
B: 4.0
C: 2.0
D: 0.1
E: 1.0
source: "MathWorks Simscape 'Tire-Road Interaction (Magic Formula)' table of typical coefficients: ice"
