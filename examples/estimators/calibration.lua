-- The seed's second example (section 4): calibrating the pose of a laser distance sensor on a robot,
-- as printed there with its evident typos fixed: the doubled comma and the doubled m_posx in the
-- measurement list, and m_posc, which repeated the name and model of m_posx.
require("estimcontext")
require("geometric")
-- state: x,y,z,rx,ry,rz of us wrt marker, and rz ry d for plane,
-- nominal: 0,0,0.1,pi,0,0 0,0,0
function calibration_model( initial_value, meas_acc, meas_acc_rob)
    local r={}
    local pos_x = Variable{ context = ctx, name="pos_x", vartype='robot', initial=0.0}
    local pos_y = Variable{ context = ctx, name="pos_y", vartype='robot', initial=0.0}
    local pos_z = Variable{ context = ctx, name="pos_z", vartype='robot', initial=0.0}
    local pos_a = Variable{ context = ctx, name="pos_a", vartype='robot', initial=0.0}
    local pos_b = Variable{ context = ctx, name="pos_b", vartype='robot', initial=0.0}
    local pos_c = Variable{ context = ctx, name="pos_c", vartype='robot', initial=0.0}
    local u_pos_x = Variable{ context = ctx, name="upos_x", vartype='uncertaintyfeature', initial=0.0}
    local u_pos_y = Variable{ context = ctx, name="upos_y", vartype='uncertaintyfeature', initial=0.0}
    local u_pos_z = Variable{ context = ctx, name="upos_z", vartype='uncertaintyfeature', initial=0.0}
    local u_pos_a = Variable{ context = ctx, name="upos_a", vartype='uncertaintyfeature', initial=0.0}
    local u_pos_b = Variable{ context = ctx, name="upos_b", vartype='uncertaintyfeature', initial=0.0}
    local u_pos_c = Variable{ context = ctx, name="upos_c", vartype='uncertaintyfeature', initial=0.0}
    local robot = translate_x(u_pos_x)*translate_y(u_pos_y)*translate_z(u_pos_z)*
                  rotate_x(u_pos_a)*rotate_y(u_pos_b)*rotate_z(u_pos_c)
    -- we do not know the relative position of the sensor image plane and the markers:
    local u_x = Variable{ context = ctx, name="x", vartype='uncertainty', initial=0.0, weight=0.04}
    local u_y = Variable{ context = ctx, name="y", vartype='uncertainty', initial=0.0, weight=0.04}
    local u_z = Variable{ context = ctx, name="z", vartype='uncertainty', initial=0.1, weight=0.04}
    local u_a = Variable{ context = ctx, name="a", vartype='uncertainty', initial=pi, weight=0.25}
    local u_b = Variable{ context = ctx, name="b", vartype='uncertainty', initial=0.0, weight=0.25}
    local u_c = Variable{ context = ctx, name="c", vartype='uncertainty', initial=0.0, weight=0.25}
    local sensor_location =
        robot*translate_x(u_x)*translate_y(u_y)*translate_z(u_z)*
        rotate_x(u_a)*rotate_y(u_b)*rotate_z(u_c)
    -- we do not know the location of the calibration plane:
    local u_plane_a
        = Variable{ context = ctx, name="plane_a", vartype='uncertainty', initial=0.0, weight=0.25}
    local u_plane_b
        = Variable{ context = ctx, name="plane_b", vartype='uncertainty', initial=0.0, weight=0.25}
    local u_plane_d
        = Variable{ context = ctx, name="plane_d", vartype='uncertainty', initial=0.0, weight=0.04}
    local calib_plane = rotate_x(u_plane_a)*rotate_y(u_plane_b)*translate_z(u_plane_d);
    local u_distance
        = Variable{ context = ctx, name="distance", vartype='uncertaintyfeature', initial=0.0, weight=1E8}

    local p1 = sensor_location*vector(constant(0), constant(0), u_distance);
    local c=Meas{
        name
        = "c",
        typeName
        = "constraint",
        model
        = { coord_z(inv(calib_plane)*p1) }
    }
    local m=Meas{
        name
        = "distance_meas",
        typeName
        = "measurement",
        model
        = { u_distance },
        cov
        = meas_acc
    }
    -- handling uncertain robot position measurements
    -- pos_x is the nominal, noisy, position of the robot
    -- u_pos_x is the underlying real position of the robot
    local m_posx = Meas{
        name
        = "pos_x_meas",
        typeName
        = "constraint",
        model
        = { u_pos_x - pos_x },
        cov
        = { meas_acc_rob}
    }
    local m_posy = Meas{
        name
        = "pos_y_meas",
        typeName
        = "constraint",
        model
        = { u_pos_y - pos_y },
        cov
        = { meas_acc_rob }
    }
    local m_posz = Meas{
        name
        = "pos_z_meas",
        typeName
        = "constraint",
        model
        = { u_pos_z - pos_z },
        cov
        = { meas_acc_rob }
    }
    local m_posa = Meas{
        name
        = "pos_a_meas",
        typeName
        = "constraint",
        model
        = { u_pos_a - pos_a },
        cov
        = { meas_acc_rob }
    }
    local m_posb = Meas{
        name
        = "pos_b_meas",
        typeName
        = "constraint",
        model
        = { u_pos_b - pos_b },
        cov
        = { meas_acc_rob }
    }
    local m_posc = Meas{
        name
        = "pos_c_meas",
        typeName
        = "constraint",
        model
        = { u_pos_c - pos_c },
        cov
        = { meas_acc_rob }
    }
    r.e=Estimator{
        context
        = ctx,
        name
        = "estimator",
        measurements
        = {c,m,m_posx,m_posy,m_posz,m_posa,m_posb,m_posc},
        uncertaintyVar = {"x","y","z","a","b","c","plane_a","plane_b","plane_d"},
        uncertaintyFeatureVar = {"distance","upos_x","upos_y","upos_z","upos_a","upos_b","upos_c"},
        initialValue
        = initial_value
    }
    return r
end

-- distances with 1 mm standard deviation, robot poses with 1E-4 (m or rad): variances;
-- --set meas_acc=... --set meas_acc_rob=... change them
r = calibration_model(nil, meas_acc or 1E-6, meas_acc_rob or 1E-8)
