-- The seed's table estimator (section 4, "Usage pattern and example"), as printed there.
-- A laser distance sensor on a 6-dof Cartesian robot measures the distance to a table of unknown
-- height and angles. Run: etasl calibrate examples/estimators/table.lua --data DATA.csv --out result.json
require("estimcontext")
require("geometric")
function table_model(initial_value, meas_acc)
    -- robot:
    local q1 = Variable{context=ctx, name="x", vartype="robot", initial=0.0, weight= 1.0}
    local q2 = Variable{context=ctx, name="y", vartype="robot", initial=0.0, weight= 1.0}
    local q3 = Variable{context=ctx, name="z", vartype="robot", initial=0.0, weight= 1.0}
    local q4 = Variable{context=ctx, name="a", vartype="robot", initial=0.0, weight= 1.0}
    local q5 = Variable{context=ctx, name="b", vartype="robot", initial=0.0, weight= 1.0}
    local q6 = Variable{context=ctx, name="c", vartype="robot", initial=0.0, weight= 1.0}
    local ee = translate_x(q1)*translate_y(q2)*translate_z(q3)*rotate_z(q4)*rotate_y(q5)*rotate_z(q6)
    -- table:
    local table_height = Variable{context=ctx, name="table_height", vartype="uncertainty", initial=0.3, weight= 1E8}
    local table_angle1 = Variable{context=ctx, name="table_angle1", vartype="uncertainty", initial=0.1, weight= 1E8}
    local table_angle2 = Variable{context=ctx, name="table_angle2", vartype="uncertainty", initial=-0.1, weight= 1E8}
    local table = translate_z( table_height) * rotate_x(table_angle1) * rotate_y(table_angle2);
    -- sensor model:
    local sensor_distance =
        Variable{context=ctx, name="sensor_distance", vartype="uncertaintyfeature", initial=0.3, weight= 1E8}
    local laser_spot
        = ee*vector(constant(0.0),constant(0.0), sensor_distance);

    local m1 = Meas{
        name = "c1",
        typeName = "constraint",
        model = coord_z(inv(table)*laser_spot)
    }
    local m2 = Meas{
        name = "distance",
        typeName = "measurement",
        model = sensor_distance,
        cov = meas_acc
    }
    local e = Estimator{
        context = ctx,
        name = "table_estimator",
        uncertaintyVar = {"table_height","table_angle1","table_angle2"},
        uncertaintyFeatureVar = {"sensor_distance"},
        measurements = {m1,m2},
        initialValue = initial_value
    }
    return e
end

-- the estimator of the example: 1 mm standard deviation of the distance (a variance of 1E-6);
-- --set meas_acc=... changes it
e = table_model(nil, meas_acc or 1E-6)
