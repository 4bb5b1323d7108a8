# A tiny variant of landscape.yaml for CI: a short window, few starts.
experiment: test-landscape
mode: landscape
model: {name: lorenz96, D: 20}
twin:
  m: 20
  m_pred: 0
  observed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
landscape:
  observed_sets:
    "6": [0, 3, 7, 10, 13, 17]
    "8": [0, 3, 5, 8, 10, 13, 15, 18]
  Rm: 50.0
  Rf: [100.0]
  starts: 6
  batches: 2
  method: flow
