<?xml version="1.0" encoding="UTF-8"?>
<!-- muscleopt sample model: the reference arm scaled (thorax and scapula 1.05, humerus 1.12, forearm 0.92, hand 0.95) (written by sample_models/make_sample_urdf.py; do not edit) -->
<robot name="arm">
  <link name="ground"/>
  <link name="thorax">
    <inertial>
      <mass value="20"/>
      <inertia ixx="0.2" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.2"/>
    </inertial>
  </link>
  <link name="scapula">
    <inertial>
      <mass value="0.7"/>
      <inertia ixx="0.007" ixy="0" ixz="0" iyy="0.007" iyz="0" izz="0.007"/>
    </inertial>
  </link>
  <link name="humerus_plane"/>
  <link name="humerus_elv"/>
  <link name="humerus">
    <inertial>
      <mass value="1.9"/>
      <inertia ixx="0.019" ixy="0" ixz="0" iyy="0.019" iyz="0" izz="0.019"/>
    </inertial>
  </link>
  <link name="ulna">
    <inertial>
      <mass value="0.6"/>
      <inertia ixx="0.006" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.006"/>
    </inertial>
  </link>
  <link name="radius">
    <inertial>
      <mass value="0.6"/>
      <inertia ixx="0.006" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.006"/>
    </inertial>
  </link>
  <link name="hand">
    <inertial>
      <mass value="0.45"/>
      <inertia ixx="0.0045" ixy="0" ixz="0" iyy="0.0045" iyz="0" izz="0.0045"/>
    </inertial>
  </link>
  <joint name="ground_thorax" type="fixed">
    <parent link="ground"/>
    <child link="thorax"/>
    <origin xyz="0 0.95 0" rpy="0.02 -0.03 0.05"/>
  </joint>
  <joint name="scapula_rotation" type="revolute">
    <parent link="thorax"/>
    <child link="scapula"/>
    <origin xyz="-0.021 0.441 0.1785" rpy="0 -0.5 0"/>
    <axis xyz="0.2 0.05 0.97"/>
    <limit lower="-0.1" upper="1.2" effort="100" velocity="10"/>
    <mimic joint="shoulder_elv" multiplier="0.4" offset="0.05"/>
  </joint>
  <joint name="elv_angle" type="revolute">
    <parent link="scapula"/>
    <child link="humerus_plane"/>
    <origin xyz="-0.0105 -0.03675 0.0105" rpy="0 0.5 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5708" upper="2.0944" effort="100" velocity="10"/>
  </joint>
  <joint name="shoulder_elv" type="revolute">
    <parent link="humerus_plane"/>
    <child link="humerus_elv"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="-0.05 0 1"/>
    <limit lower="0" upper="2.5" effort="100" velocity="10"/>
  </joint>
  <joint name="shoulder_rot" type="continuous">
    <parent link="humerus_elv"/>
    <child link="humerus"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="elbow_flexion" type="revolute">
    <parent link="humerus"/>
    <child link="ulna"/>
    <origin xyz="0.006832 -0.325248 -0.013776" rpy="0 0 0"/>
    <axis xyz="0.0494 0.0366 0.9981"/>
    <limit lower="0" upper="2.4" effort="100" velocity="10"/>
  </joint>
  <joint name="pro_sup" type="revolute">
    <parent link="ulna"/>
    <child link="radius"/>
    <origin xyz="0.000368 -0.01058 0.0184" rpy="0 0 0"/>
    <axis xyz="-0.0171 0.9924 -0.1219"/>
    <limit lower="-1.4" upper="1.4" effort="100" velocity="10"/>
  </joint>
  <joint name="radiocarpal" type="fixed">
    <parent link="radius"/>
    <child link="hand"/>
    <origin xyz="0.01656 -0.2162 0.023" rpy="0 -0.2 0.1"/>
  </joint>
  <muscles version="1">
    <Coordinate name="shoulder_rot">
      <default_value>0.1</default_value>
      <range>-1 1.3</range>
    </Coordinate>
    <Coordinate name="elbow_flexion">
      <default_value>0.3</default_value>
    </Coordinate>
    <WrapCylinder name="TRI_cyl" link="humerus">
      <xyz_body_rotation>-0.14015 -0.00628 0.155</xyz_body_rotation>
      <translation>0.003136 -0.326928 -0.013328</translation>
      <radius>0.01792</radius>
      <length>0.056</length>
      <quadrant>-x</quadrant>
    </WrapCylinder>
    <Thelen2003Muscle name="DELT1">
      <max_isometric_force>1142.6</max_isometric_force>
      <optimal_fiber_length>0.0976</optimal_fiber_length>
      <tendon_slack_length>0.075</tendon_slack_length>
      <pennation_angle_at_optimal>0.384</pennation_angle_at_optimal>
      <max_contraction_velocity>10</max_contraction_velocity>
      <KshapeActive>0.45</KshapeActive>
      <KshapePassive>5</KshapePassive>
      <Af>0.25</Af>
      <Flen>1.4</Flen>
      <FmaxTendonStrain>0.033</FmaxTendonStrain>
      <FmaxMuscleStrain>0.6</FmaxMuscleStrain>
      <GeometryPath>
        <PathPoint name="DELT1-P1" link="scapula"><location>0.0315 0 0.021</location></PathPoint>
        <PathPoint name="DELT1-P2" link="humerus"><location>0.028 -0.0224 0.0112</location></PathPoint>
        <PathPoint name="DELT1-P3" link="humerus"><location>0.0112 -0.1344 0.0056</location></PathPoint>
      </GeometryPath>
    </Thelen2003Muscle>
    <Millard2012EquilibriumMuscle name="DELT3">
      <max_isometric_force>944.7</max_isometric_force>
      <optimal_fiber_length>0.1367</optimal_fiber_length>
      <tendon_slack_length>0.038</tendon_slack_length>
      <pennation_angle_at_optimal>0.314</pennation_angle_at_optimal>
      <max_contraction_velocity>10</max_contraction_velocity>
      <fiber_damping>0.1</fiber_damping>
      <ignore_tendon_compliance>false</ignore_tendon_compliance>
      <ActiveForceLengthCurve><min_norm_active_fiber_length>0.47</min_norm_active_fiber_length><transition_norm_fiber_length>0.73</transition_norm_fiber_length><max_norm_active_fiber_length>1.8123</max_norm_active_fiber_length><shallow_ascending_slope>0.8616</shallow_ascending_slope><minimum_value>0</minimum_value></ActiveForceLengthCurve>
      <TendonForceLengthCurve><strain_at_one_norm_force>0.049</strain_at_one_norm_force></TendonForceLengthCurve>
      <GeometryPath>
        <PathPoint name="DELT3-P1" link="scapula"><location>-0.063 0 -0.0105</location></PathPoint>
        <PathPoint name="DELT3-P2" link="humerus"><location>-0.028 -0.0224 0.0056</location></PathPoint>
        <PathPoint name="DELT3-P3" link="humerus"><location>0 -0.1232 0.0112</location></PathPoint>
      </GeometryPath>
    </Millard2012EquilibriumMuscle>
    <Thelen2003Muscle name="PECM1">
      <max_isometric_force>983.4</max_isometric_force>
      <optimal_fiber_length>0.1025</optimal_fiber_length>
      <tendon_slack_length>0.06</tendon_slack_length>
      <pennation_angle_at_optimal>0.297</pennation_angle_at_optimal>
      <max_contraction_velocity>10</max_contraction_velocity>
      <KshapeActive>0.45</KshapeActive>
      <KshapePassive>5</KshapePassive>
      <Af>0.25</Af>
      <Flen>1.4</Flen>
      <FmaxTendonStrain>0.033</FmaxTendonStrain>
      <FmaxMuscleStrain>0.6</FmaxMuscleStrain>
      <GeometryPath>
        <PathPoint name="PECM1-P1" link="thorax"><location>0.084 0.399 0.0315</location></PathPoint>
        <PathPoint name="PECM1-P2" link="humerus"><location>0.0168 -0.0672 0.0056</location></PathPoint>
      </GeometryPath>
    </Thelen2003Muscle>
    <Thelen2003Muscle name="LAT">
      <max_isometric_force>1129.7</max_isometric_force>
      <optimal_fiber_length>0.2317</optimal_fiber_length>
      <tendon_slack_length>0.077</tendon_slack_length>
      <pennation_angle_at_optimal>0.349</pennation_angle_at_optimal>
      <max_contraction_velocity>10</max_contraction_velocity>
      <KshapeActive>0.45</KshapeActive>
      <KshapePassive>5</KshapePassive>
      <Af>0.25</Af>
      <Flen>1.4</Flen>
      <FmaxTendonStrain>0.033</FmaxTendonStrain>
      <FmaxMuscleStrain>0.6</FmaxMuscleStrain>
      <GeometryPath>
        <PathPoint name="LAT-P1" link="thorax"><location>-0.0945 0.231 0.021</location></PathPoint>
        <ConditionalPathPoint name="LAT-P2" link="humerus">
          <location>-0.0224 -0.0448 -0.0112</location>
          <coordinate>shoulder_elv</coordinate>
          <range>0.8 2.5</range>
        </ConditionalPathPoint>
        <PathPoint name="LAT-P3" link="humerus"><location>0.0056 -0.0672 0</location></PathPoint>
      </GeometryPath>
    </Thelen2003Muscle>
    <Millard2012EquilibriumMuscle name="BIClong">
      <max_isometric_force>624.3</max_isometric_force>
      <optimal_fiber_length>0.1157</optimal_fiber_length>
      <tendon_slack_length>0.235</tendon_slack_length>
      <pennation_angle_at_optimal>0</pennation_angle_at_optimal>
      <max_contraction_velocity>10</max_contraction_velocity>
      <fiber_damping>0.1</fiber_damping>
      <ignore_tendon_compliance>false</ignore_tendon_compliance>
      <ActiveForceLengthCurve><min_norm_active_fiber_length>0.47</min_norm_active_fiber_length><transition_norm_fiber_length>0.73</transition_norm_fiber_length><max_norm_active_fiber_length>1.8123</max_norm_active_fiber_length><shallow_ascending_slope>0.8616</shallow_ascending_slope><minimum_value>0</minimum_value></ActiveForceLengthCurve>
      <TendonForceLengthCurve><strain_at_one_norm_force>0.049</strain_at_one_norm_force></TendonForceLengthCurve>
      <GeometryPath>
        <PathPoint name="BIClong-P1" link="scapula"><location>-0.021 -0.021 0.021</location></PathPoint>
        <PathPoint name="BIClong-P2" link="humerus"><location>0.0224 -0.056 0.0056</location></PathPoint>
        <PathPoint name="BIClong-P3" link="humerus"><location>0.028 -0.28 0</location></PathPoint>
        <PathPoint name="BIClong-P4" link="radius"><location>0.0069 -0.04416 0.00184</location></PathPoint>
      </GeometryPath>
    </Millard2012EquilibriumMuscle>
    <Thelen2003Muscle name="TRIlong">
      <max_isometric_force>798.5</max_isometric_force>
      <optimal_fiber_length>0.134</optimal_fiber_length>
      <tendon_slack_length>0.17</tendon_slack_length>
      <pennation_angle_at_optimal>0.209</pennation_angle_at_optimal>
      <max_contraction_velocity>10</max_contraction_velocity>
      <KshapeActive>0.45</KshapeActive>
      <KshapePassive>5</KshapePassive>
      <Af>0.25</Af>
      <Flen>1.4</Flen>
      <FmaxTendonStrain>0.033</FmaxTendonStrain>
      <FmaxMuscleStrain>0.6</FmaxMuscleStrain>
      <GeometryPath>
        <PathPoint name="TRIlong-P1" link="scapula"><location>-0.04725 -0.042 0.01575</location></PathPoint>
        <PathPoint name="TRIlong-P2" link="humerus"><location>-0.0224 -0.168 -0.0056</location></PathPoint>
        <PathPoint name="TRIlong-P3" link="ulna"><location>-0.02024 0.01012 -0.00092</location></PathPoint>
        <PathWrap><wrap_object>TRI_cyl</wrap_object><method>hybrid</method><range>-1 -1</range></PathWrap>
      </GeometryPath>
    </Thelen2003Muscle>
    <Thelen2003Muscle name="BRA">
      <max_isometric_force>987.3</max_isometric_force>
      <optimal_fiber_length>0.0858</optimal_fiber_length>
      <tendon_slack_length>0.0535</tendon_slack_length>
      <pennation_angle_at_optimal>0</pennation_angle_at_optimal>
      <max_contraction_velocity>10</max_contraction_velocity>
      <KshapeActive>0.45</KshapeActive>
      <KshapePassive>5</KshapePassive>
      <Af>0.25</Af>
      <Flen>1.4</Flen>
      <FmaxTendonStrain>0.033</FmaxTendonStrain>
      <FmaxMuscleStrain>0.6</FmaxMuscleStrain>
      <GeometryPath>
        <PathPoint name="BRA-P1" link="humerus"><location>0.00784 -0.1904 -0.00224</location></PathPoint>
        <PathPoint name="BRA-P2" link="ulna"><location>-0.00276 -0.0276 -0.00092</location></PathPoint>
      </GeometryPath>
    </Thelen2003Muscle>
    <Millard2012EquilibriumMuscle name="PT">
      <max_isometric_force>566.2</max_isometric_force>
      <optimal_fiber_length>0.0492</optimal_fiber_length>
      <tendon_slack_length>0.098</tendon_slack_length>
      <pennation_angle_at_optimal>0.1745</pennation_angle_at_optimal>
      <max_contraction_velocity>10</max_contraction_velocity>
      <fiber_damping>0.1</fiber_damping>
      <ignore_tendon_compliance>false</ignore_tendon_compliance>
      <ActiveForceLengthCurve><min_norm_active_fiber_length>0.47</min_norm_active_fiber_length><transition_norm_fiber_length>0.73</transition_norm_fiber_length><max_norm_active_fiber_length>1.8123</max_norm_active_fiber_length><shallow_ascending_slope>0.8616</shallow_ascending_slope><minimum_value>0</minimum_value></ActiveForceLengthCurve>
      <TendonForceLengthCurve><strain_at_one_norm_force>0.049</strain_at_one_norm_force></TendonForceLengthCurve>
      <GeometryPath>
        <PathPoint name="PT-P1" link="humerus"><location>0.00448 -0.3136 0.0336</location></PathPoint>
        <PathPoint name="PT-P2" link="radius"><location>0.0092 -0.092 0.0138</location></PathPoint>
        <PathPoint name="PT-P3" link="radius"><location>0.01104 -0.1104 0.0184</location></PathPoint>
      </GeometryPath>
    </Millard2012EquilibriumMuscle>
    <Thelen2003Muscle name="FCR">
      <max_isometric_force>407.9</max_isometric_force>
      <optimal_fiber_length>0.0628</optimal_fiber_length>
      <tendon_slack_length>0.18</tendon_slack_length>
      <pennation_angle_at_optimal>0.0524</pennation_angle_at_optimal>
      <max_contraction_velocity>10</max_contraction_velocity>
      <KshapeActive>0.45</KshapeActive>
      <KshapePassive>5</KshapePassive>
      <Af>0.25</Af>
      <Flen>1.4</Flen>
      <FmaxTendonStrain>0.033</FmaxTendonStrain>
      <FmaxMuscleStrain>0.6</FmaxMuscleStrain>
      <GeometryPath>
        <PathPoint name="FCR-P1" link="humerus"><location>0.00224 -0.3192 0.03136</location></PathPoint>
        <PathPoint name="FCR-P2" link="hand"><location>0.0095 0.0095 0.0095</location></PathPoint>
      </GeometryPath>
    </Thelen2003Muscle>
  </muscles>
</robot>
