"""Goal assignment: which goal each robot heads for, decided from what it senses and hears.

Strategies, each owning its state:
- `batched.SwapAssignment`: every robot of B scenes at once (gpg-eval, training);
- `robot.RobotSwapAssignment`: one robot from its messages (RobotController,
  robot_agent), the same step spread over its exchange rounds, with the fields
  it adds to every feature message (`robot.SwapFields`);
- `NoAssignment` / `NoRobotAssignment`: the paper's nearest goals, no state.

`swaps` holds the math both forms share (candidates, proposals, the swap of a
mutual pair, spares' stand-by points, contested goals); `custody` the free
goals of a list longer than the swarm, kept by robots and traded in pairs'
pools; `settle` the swap steps before anyone moves; `auction` the auction that
follows them; `loss` the robots presumed gone and the goals they leave;
`groups` the robots that start out of each other's earshot; `notes` what
gpg-eval and gpg-swarm tell the user of a scene.
"""
