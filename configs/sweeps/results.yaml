# docs/results.md, "Generated missions": 100 surveillance + 100 dynamic missions, every
# objective, ideal vehicle, 180 s each (1200 runs).
name: results
families: [surveillance, dynamic]
seeds: 100
objectives: [paper, gain, rate, greedy, fresh, patrol]
vehicle_models: [ideal]
duration_s: 180
