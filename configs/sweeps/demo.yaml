# `make sweep-demo`: 2 families x 10 seeds x 2 objectives = 40 missions of 600 s.
name: demo
families: [surveillance, dynamic]
seeds: 10
objectives: [paper, rate]
vehicle_models: [ideal]
duration_s: 600
