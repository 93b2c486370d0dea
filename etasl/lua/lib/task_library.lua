-- require("task_library"): the task helpers of the seed's demonstrator.
-- CollisionConstraint{ context, name, list, K, margin, priority }: keeps link capsules apart;
-- desired_joint_positions(ctx, name, namedvalues, K, weight): background posture constraints;
-- trajectory_circular(pathv, center, radius): a circle parametrised by arc length;
-- link_distance(pair): the surface distance of two link capsules.

local B = ...
require("context")

function CollisionConstraint(arg) return B.table_call("CollisionConstraint", arg) end

function desired_joint_positions(context, name, namedvalues, K, weight)
    return B.call("desired_joint_positions", context, name, namedvalues, K, weight)
end

-- the surface distance of the two capsules of one entry of a robot's linklist
function link_distance(pair) return B.call("link_distance", pair) end

function trajectory_circular(pathv, center, radius)
    return B.call("geometric.trajectory_circular", pathv, center, radius)
end

return {
    CollisionConstraint = CollisionConstraint, desired_joint_positions = desired_joint_positions,
    trajectory_circular = trajectory_circular, link_distance = link_distance,
}
