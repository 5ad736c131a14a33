"""The hand and the object as models: descriptions, MJCF, kinematics, the controller's
dynamics model (M, g, J_H via MuJoCo), the initial grasp (and whether it can follow a moved
object) and rotation helpers."""
