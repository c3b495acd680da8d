# Truth surface of the plant mismatch_D_p15: esm/data/surfaces/gravel.yaml with the peak friction
# coefficient D at +15 % of nominal (0.6 -> 0.69); every other key as gravel (a full copy: the surface
# loader has no 'base:'). Magic Formula MF(s) = D sin(C atan(B s - E (B s - atan(B s)))), dimensionless.
name: gravel_D_p15
B: 1.5289
C: 1.0901
D: 0.69                 # [-] peak friction: gravel's 0.6 +15 %
E: -0.95084
source: "gravel with D +15 % (model mismatch truth, planner/plants); otherwise the paper authors' gravel tyre (Velenis, Tsiotras, Lu 2007), as given in ../shared/spec/MODEL.md"
