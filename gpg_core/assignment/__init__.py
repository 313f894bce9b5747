"""Goal assignment: which goal each robot heads for, decided from what it senses and hears.

One protocol (`protocol`): every robot floods a table of where the robots stood when
they joined the goal list, and plans CAPT's assignment from it once it stands quiet
(`plan`); until its first plan it heads for its goal in the CAPT of the robots it
senses. `links` says whom a robot listens to; `batched.Assignment` runs the rounds of
every robot of B scenes at once, with every round's time counted (gpg-eval,
training), and `robot.RobotAssignment` one robot's (robot_agent), the same function
on a slice; `spares` where robots without a goal stand; `groups` the robots that
start out of each other's earshot and the decentralised bound; `notes` what gpg-eval
and gpg-swarm tell the user of a scene.
"""
