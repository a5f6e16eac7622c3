# Goal sets for base_sim_node (deploy.launch goals:=$(find fcmnet)/config/deploy_goals.yaml), in
# arena units: each set lists one [x, y] goal per robot (5 here) and, optionally, where the robots
# start (at rest); without starts they go on from where they are.
- starts: [[-0.8, -0.8], [0.8, -0.8], [0.8, 0.8], [-0.8, 0.8], [0.0, 0.0]]
  goals: [[0.8, 0.8], [-0.8, 0.8], [-0.8, -0.8], [0.8, -0.8], [0.0, 0.5]]
- goals: [[0.0, -0.6], [0.6, 0.0], [0.0, 0.6], [-0.6, 0.0], [0.0, 0.0]]
- goals: [[-0.5, 0.5], [0.5, 0.5], [0.5, -0.5], [-0.5, -0.5], [0.9, 0.0]]
