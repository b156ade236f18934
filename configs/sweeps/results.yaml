# docs/results.md, "Generated missions": 100 surveillance + 100 dynamic missions, every
# objective, ideal vehicle, 180 s each (800 runs).
name: results
families: [surveillance, dynamic]
seeds: 100
objectives: [paper, gain, rate, greedy]
vehicle_models: [ideal]
duration_s: 180
