-- require("pbd"): programming by demonstration (etasl.pbd) in a Lua spec.
-- DemonstratedTrajectory{ context = ctx, name = '...', model = 'file.pbd.json', duration = seconds
--                         (or progress = expression), weight, K, progress_weight, progress_K, start_time,
--                         component (a model of two groups: the group to start on, 1 or 2) }
-- declares the shape parameters x (and the progress s) of a fitted trajectory model as feature
-- variables with the soft constraints that keep them likely, and returns the trajectory:
--   traj.position      p(s, x): a Vector for 3 dof, else a list of scalar expressions
--   traj:at(s)         p at another progress value or expression
--   traj:mean(s [, k]) b(s), the mean trajectory (of the selected group, or of group k)
--   traj.progress, traj.shape, traj.shape_names, traj.progress_name, traj.duration_input
--   traj.consistency   the executed part's NIS over its 99 % bound (written by etasl.pbd.supervisor):
--                      Monitor{ expr = traj.consistency, upper = 1, ... } raises e_inconsistent
-- TrajectorySupervisor{ context = ctx, trajectory = traj, executed = robot position, period, probability }
-- writes traj.consistency in every run of the spec (and follows the nearest group of a two-group model).
-- A model file comes from `etasl pbd fit` (or etasl.pbd.model_file.save_model); the file is found
-- like readFromFile's (the path as given, else beside the spec; in the service, only among the
-- files uploaded with it).

local B = ...
require("context")

function DemonstratedTrajectory(arg) return B.table_call("DemonstratedTrajectory", arg) end
function TrajectorySupervisor(arg) return B.table_call("TrajectorySupervisor", arg) end

return { DemonstratedTrajectory = DemonstratedTrajectory, TrajectorySupervisor = TrajectorySupervisor }
