<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="quarter_car"
  guid="{c4a9e2f1-7b3d-4c6e-8a15-2e9b0f4d6c20}"
  description="Quarter car with a LOLI damper F(v, a, ...); the relative acceleration is solved from the implicit equation by Newton iteration inside the FMU"
  author="the loli project"
  version="0.2.0"
  license="MIT OR Apache-2.0 (see documentation/licenses)"
  generationTool="loli 0.2.0"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <ModelExchange
    modelIdentifier="quarter_car"
    completedIntegratorStepNotNeeded="false"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    canNotUseMemoryManagementFunctions="true"/>
  <CoSimulation
    modelIdentifier="quarter_car"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="1"><BaseUnit/></Unit>
    <Unit name="m"><BaseUnit m="1"/><DisplayUnit name="mm" factor="1000"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/><DisplayUnit name="km/h" factor="3.6"/><DisplayUnit name="mm/s" factor="1000"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/><DisplayUnit name="g" factor="0.10197162129779283"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/><DisplayUnit name="kN" factor="0.001"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/><DisplayUnit name="kN/m" factor="0.001"/><DisplayUnit name="N/mm" factor="0.001"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="J"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="W"><BaseUnit kg="1" m="2" s="-3"/></Unit>
    <Unit name="s"><BaseUnit s="1"/><DisplayUnit name="ms" factor="1000"/></Unit>
    <Unit name="Hz"><BaseUnit s="-1"/></Unit>
    <Unit name="degC"><BaseUnit K="1" offset="273.15"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Length"><Real quantity="Length" unit="m" displayUnit="mm"/></SimpleType>
    <SimpleType name="Velocity"><Real quantity="Velocity" unit="m/s" displayUnit="mm/s"/></SimpleType>
    <SimpleType name="VehicleSpeed"><Real quantity="Velocity" unit="m/s" displayUnit="km/h"/></SimpleType>
    <SimpleType name="Acceleration"><Real quantity="Acceleration" unit="m/s2"/></SimpleType>
    <SimpleType name="Force"><Real quantity="Force" unit="N"/></SimpleType>
    <SimpleType name="Stiffness"><Real quantity="TranslationalSpringConstant" unit="N/m" displayUnit="kN/m"/></SimpleType>
    <SimpleType name="Mass"><Real quantity="Mass" unit="kg"/></SimpleType>
    <SimpleType name="Energy"><Real quantity="Energy" unit="J"/></SimpleType>
    <SimpleType name="Power"><Real quantity="Power" unit="W"/></SimpleType>
    <SimpleType name="Time"><Real quantity="Time" unit="s"/></SimpleType>
    <SimpleType name="Frequency"><Real quantity="Frequency" unit="Hz"/></SimpleType>
    <SimpleType name="Temperature"><Real quantity="ThermodynamicTemperature" unit="degC" min="-273.15"/></SimpleType>
    <SimpleType name="Control"><Real quantity="Control" unit="1"/></SimpleType>
    <SimpleType name="RoadProfile">
      <Enumeration>
        <Item name="external" value="0" description="the input z0"/>
        <Item name="harmonic" value="1" description="road_amplitude * sin(2 pi road_frequency t)"/>
        <Item name="iso8608" value="2" description="ISO 8608 random road of class road_class at vehicle_speed"/>
        <Item name="bump" value="3" description="cosine bump of height road_amplitude and length bump_length"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="RoadClass">
      <Enumeration>
        <Item name="A" value="1" description="very good"/>
        <Item name="B" value="2" description="good"/>
        <Item name="C" value="3" description="average"/>
        <Item name="D" value="4" description="poor"/>
        <Item name="E" value="5" description="very poor"/>
        <Item name="F" value="6"/>
        <Item name="G" value="7"/>
        <Item name="H" value="8"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="Integrator">
      <Enumeration>
        <Item name="adaptive" value="0" description="Dormand-Prince 5(4) with error control (rtol, atol)"/>
        <Item name="rk4" value="1" description="fixed-step RK4 with internal_step, refused beyond its stability limit"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="DamperChoice">
      <Enumeration quantity="DamperParameterFile">
        <!-- damper items: `loli pack` writes one item per packed parameter file -->
        <Item name="damper" value="1" description="resources/damper.json"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Parameter files loaded, well-posedness margin, states saved and restored"/>
    <Category name="logStatusWarning" description="Warnings, e.g. damper inputs outside the training box"/>
    <Category name="logStatusError" description="Errors: Newton failures, ill-posed masses, bad inputs, illegal call sequences"/>
    <Category name="logAll" description="Everything"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="4" stepSize="0.001"/>
  <ModelVariables>

    <!-- 1 --><ScalarVariable name="z0" valueReference="0" causality="input" variability="continuous" description="Road height (used when road = external)"><Real declaredType="Length" start="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="u" valueReference="1" causality="input" variability="continuous" description="Damper control signal, in the unit of the parameter file's control input (used if the damper parameter file maps an input to u)"><Real declaredType="Control" start="0"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="T" valueReference="2" causality="input" variability="continuous" description="Damper oil temperature (used if the damper parameter file maps an input to T)"><Real declaredType="Temperature" start="20"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="m1" valueReference="10" causality="parameter" variability="fixed" initial="exact" description="Unsprung (wheel) mass"><Real declaredType="Mass" start="40" min="0.01" max="10000"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="m2" valueReference="11" causality="parameter" variability="fixed" initial="exact" description="Sprung (body) mass of the quarter"><Real declaredType="Mass" start="300" min="0.1" max="100000"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="k1" valueReference="12" causality="parameter" variability="fixed" initial="exact" description="Tyre stiffness"><Real declaredType="Stiffness" start="200000" min="1" max="1e9"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="k2" valueReference="13" causality="parameter" variability="fixed" initial="exact" description="Suspension spring stiffness"><Real declaredType="Stiffness" start="20000" min="1" max="1e9"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="road_frequency" valueReference="14" causality="parameter" variability="fixed" initial="exact" description="Frequency of the harmonic road (road = harmonic)"><Real declaredType="Frequency" start="2" min="0" max="200"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="road_amplitude" valueReference="15" causality="parameter" variability="fixed" initial="exact" description="Amplitude of the harmonic road (road = harmonic), height of the bump (road = bump)"><Real declaredType="Length" start="0.005" min="-1" max="1"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="vehicle_speed" valueReference="16" causality="parameter" variability="fixed" initial="exact" description="Vehicle speed over the ISO 8608 road and the bump"><Real declaredType="VehicleSpeed" start="20" min="0.01" max="150"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="bump_length" valueReference="17" causality="parameter" variability="fixed" initial="exact" description="Length of the cosine bump (road = bump)"><Real declaredType="Length" start="0.5" min="0.001" max="1000"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="bump_start" valueReference="18" causality="parameter" variability="fixed" initial="exact" description="Time at which the wheel reaches the bump (road = bump)"><Real declaredType="Time" start="0.5"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="internal_step" valueReference="19" causality="parameter" variability="fixed" initial="exact" description="Fixed RK4 step (integrator = rk4) or the first trial step of the adaptive integrator; each stage solves the implicit acceleration"><Real declaredType="Time" start="0.0001" min="1e-9" max="1"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="damper_length_offset" valueReference="20" causality="parameter" variability="fixed" initial="exact" description="Damper length at static equilibrium in the coordinates of the training data (for models with an input l)"><Real declaredType="Length" start="0"/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="road" valueReference="30" causality="parameter" variability="fixed" initial="exact" description="Road profile"><Enumeration declaredType="RoadProfile" start="1"/></ScalarVariable>
    <!-- 16 --><ScalarVariable name="road_class" valueReference="31" causality="parameter" variability="fixed" initial="exact" description="ISO 8608 road class (road = iso8608)"><Enumeration declaredType="RoadClass" start="3"/></ScalarVariable>
    <!-- 17 --><ScalarVariable name="road_seed" valueReference="32" causality="parameter" variability="fixed" initial="exact" description="Random seed of the ISO 8608 road phases (road = iso8608)"><Integer start="1"/></ScalarVariable>
    <!-- 18 --><ScalarVariable name="parameterFile" valueReference="40" causality="parameter" variability="fixed" initial="exact" description="LOLI damper parameter file (path or file: URI) to use instead of the packed one chosen by 'damper'; empty: the packed one"><String start=""/></ScalarVariable>
    <!-- 19 --><ScalarVariable name="z1" valueReference="100" causality="output" variability="continuous" initial="calculated" description="Unsprung mass position from static equilibrium (state)"><Real declaredType="Length"/></ScalarVariable>
    <!-- 20 --><ScalarVariable name="z2" valueReference="101" causality="output" variability="continuous" initial="calculated" description="Sprung mass position from static equilibrium (state)"><Real declaredType="Length"/></ScalarVariable>
    <!-- 21 --><ScalarVariable name="z1_dot" valueReference="102" causality="output" variability="continuous" initial="calculated" description="Unsprung mass velocity (state), der(z1)"><Real derivative="19" declaredType="Velocity"/></ScalarVariable>
    <!-- 22 --><ScalarVariable name="z2_dot" valueReference="103" causality="output" variability="continuous" initial="calculated" description="Sprung mass velocity (state), der(z2)"><Real derivative="20" declaredType="Velocity"/></ScalarVariable>
    <!-- 23 --><ScalarVariable name="z1_ddot" valueReference="104" causality="output" variability="continuous" initial="calculated" description="Unsprung mass acceleration, der(z1_dot)"><Real derivative="21" declaredType="Acceleration"/></ScalarVariable>
    <!-- 24 --><ScalarVariable name="z2_ddot" valueReference="105" causality="output" variability="continuous" initial="calculated" description="Sprung mass (body) acceleration, der(z2_dot)"><Real derivative="22" declaredType="Acceleration"/></ScalarVariable>
    <!-- 25 --><ScalarVariable name="l" valueReference="106" causality="output" variability="continuous" initial="calculated" description="Damper deflection l = z2 - z1 (positive in extension)"><Real declaredType="Length"/></ScalarVariable>
    <!-- 26 --><ScalarVariable name="l_dot" valueReference="107" causality="output" variability="continuous" initial="calculated" description="Damper relative velocity"><Real declaredType="Velocity"/></ScalarVariable>
    <!-- 27 --><ScalarVariable name="l_ddot" valueReference="108" causality="output" variability="continuous" initial="calculated" description="Damper relative acceleration, solved from the implicit equation"><Real declaredType="Acceleration"/></ScalarVariable>
    <!-- 28 --><ScalarVariable name="F_d" valueReference="109" causality="output" variability="continuous" initial="calculated" description="Damper force of the model (positive in rebound), including its force at rest"><Real declaredType="Force"/></ScalarVariable>
    <!-- 29 --><ScalarVariable name="F_tyre" valueReference="110" causality="output" variability="continuous" initial="calculated" description="Dynamic tyre force k1*(z0 - z1)"><Real declaredType="Force"/></ScalarVariable>
    <!-- 30 --><ScalarVariable name="z0_road" valueReference="111" causality="output" variability="continuous" initial="calculated" description="Road height in use (built-in profile or the input z0)"><Real declaredType="Length"/></ScalarVariable>
    <!-- 31 --><ScalarVariable name="wellposedness_margin" valueReference="112" causality="output" variability="continuous" initial="calculated" description="Smallest 1 + mu*dF/da seen so far (must stay > 0 for a unique acceleration)"><Real unit="1"/></ScalarVariable>
    <!-- 32 --><ScalarVariable name="W_road" valueReference="113" causality="output" variability="continuous" initial="calculated" description="Work done by the road on the tyre (state); in Model Exchange with road = external the FMU cannot know dz0/dt and counts only the built-in profiles"><Real declaredType="Energy"/></ScalarVariable>
    <!-- 33 --><ScalarVariable name="E_damper" valueReference="114" causality="output" variability="continuous" initial="calculated" description="Damper energy, integral of F_d * l_dot dt (state: dissipated heat plus the work of the force at rest)"><Real declaredType="Energy"/></ScalarVariable>
    <!-- 34 --><ScalarVariable name="E_stored" valueReference="115" causality="output" variability="continuous" initial="calculated" description="Kinetic energy plus spring and tyre energy, from static equilibrium"><Real declaredType="Energy"/></ScalarVariable>
    <!-- 35 --><ScalarVariable name="newton_iterations" valueReference="130" causality="output" variability="discrete" initial="calculated" description="Largest number of Newton iterations in a stage of the last internal step (co-simulation) or derivative evaluation (Model Exchange)"><Integer/></ScalarVariable>
    <!-- 36 --><ScalarVariable name="newton_iterations_mean" valueReference="116" causality="output" variability="continuous" initial="calculated" description="Mean Newton iterations per solve so far"><Real unit="1"/></ScalarVariable>
    <!-- 37 --><ScalarVariable name="integrator" valueReference="33" causality="parameter" variability="fixed" initial="exact" description="Co-simulation integrator (Model Exchange: the master's)"><Enumeration declaredType="Integrator" start="0"/></ScalarVariable>
    <!-- 38 --><ScalarVariable name="rtol" valueReference="21" causality="parameter" variability="fixed" initial="exact" description="Relative tolerance of the adaptive integrator's local error"><Real unit="1" start="1e-6" min="1e-14" max="0.1"/></ScalarVariable>
    <!-- 39 --><ScalarVariable name="atol" valueReference="22" causality="parameter" variability="fixed" initial="exact" description="Absolute tolerance of the adaptive integrator's local error (in the states' units)"><Real unit="1" start="1e-9" min="1e-300" max="1e-3"/></ScalarVariable>
    <!-- 40 --><ScalarVariable name="max_stages" valueReference="34" causality="parameter" variability="fixed" initial="exact" description="Work budget: at most this many integrator stages (each a Newton solve) per fmi2DoStep; beyond it the step is discarded"><Integer start="10000000" min="7"/></ScalarVariable>
    <!-- 41 --><ScalarVariable name="internal_steps" valueReference="131" causality="output" variability="discrete" initial="calculated" description="Internal integrator steps taken so far (co-simulation) or completed integrator steps (Model Exchange)"><Integer/></ScalarVariable>
    <!-- 42 --><ScalarVariable name="damper" valueReference="35" causality="parameter" variability="fixed" initial="exact" description="Which packed damper parameter file to use (parameterFile, when set, wins)"><Enumeration declaredType="DamperChoice" start="1"/></ScalarVariable>
    <!-- 43 --><ScalarVariable name="damper_fingerprint" valueReference="132" causality="output" variability="discrete" initial="calculated" description="Fingerprint of the damper parameter file in use: its FNV-1a hash folded to 31 bits, as `loli pack` and the model card print it"><Integer/></ScalarVariable>
    <!-- 44 --><ScalarVariable name="P_road" valueReference="117" causality="local" variability="continuous" initial="calculated" description="Power of the road on the tyre, der(W_road)"><Real derivative="32" declaredType="Power"/></ScalarVariable>
    <!-- 45 --><ScalarVariable name="P_damper" valueReference="118" causality="local" variability="continuous" initial="calculated" description="Damper power F_d * l_dot, der(E_damper)"><Real derivative="33" declaredType="Power"/></ScalarVariable>
    <!-- 46 --><ScalarVariable name="metrics_start" valueReference="23" causality="parameter" variability="fixed" initial="exact" description="The ride figures (comfort_wk_rms ... damper_power_mean) count from this time on, leaving out the start's transient"><Real declaredType="Time" start="0" min="0"/></ScalarVariable>
    <!-- 47 --><ScalarVariable name="comfort_wk_rms" valueReference="119" causality="output" variability="continuous" initial="calculated" description="Comfort: ISO 2631-1 W_k frequency-weighted RMS of the body's vertical acceleration z2_ddot since metrics_start (the standard's analogue filter, integrated with the state)"><Real declaredType="Acceleration"/></ScalarVariable>
    <!-- 48 --><ScalarVariable name="tyre_load_dyn_rms" valueReference="120" causality="output" variability="continuous" initial="calculated" description="Road holding: RMS of the dynamic tyre load over the static load (m1 + m2) g since metrics_start"><Real unit="1"/></ScalarVariable>
    <!-- 49 --><ScalarVariable name="tyre_liftoff_fraction" valueReference="121" causality="output" variability="continuous" initial="calculated" description="Fraction of the time since metrics_start with the (linear) tyre's total load below zero"><Real unit="1" min="0" max="1"/></ScalarVariable>
    <!-- 50 --><ScalarVariable name="travel_rms" valueReference="122" causality="output" variability="continuous" initial="calculated" description="Rattle space: RMS of the suspension travel z2 - z1 since metrics_start"><Real declaredType="Length"/></ScalarVariable>
    <!-- 51 --><ScalarVariable name="travel_max" valueReference="123" causality="output" variability="continuous" initial="calculated" description="Rattle space: largest |z2 - z1| since metrics_start"><Real declaredType="Length"/></ScalarVariable>
    <!-- 52 --><ScalarVariable name="damper_power_mean" valueReference="124" causality="output" variability="continuous" initial="calculated" description="Mean power the damper dissipated since metrics_start"><Real declaredType="Power"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="19" dependencies="19"/>
      <Unknown index="20" dependencies="20"/>
      <Unknown index="21" dependencies="21"/>
      <Unknown index="22" dependencies="22"/>
      <Unknown index="23" dependencies="1 2 3 19 20 21 22 33"/>
      <Unknown index="24" dependencies="1 2 3 19 20 21 22 33"/>
      <Unknown index="25" dependencies="19 20"/>
      <Unknown index="26" dependencies="21 22"/>
      <Unknown index="27" dependencies="1 2 3 19 20 21 22 33"/>
      <Unknown index="28" dependencies="1 2 3 19 20 21 22 33"/>
      <Unknown index="29" dependencies="1 19"/>
      <Unknown index="30" dependencies="1"/>
      <Unknown index="31" dependencies="1 2 3 19 20 21 22 33"/>
      <Unknown index="32" dependencies="1 32"/>
      <Unknown index="33" dependencies="33"/>
      <Unknown index="34" dependencies="1 19 20 21 22"/>
      <Unknown index="35" dependencies=""/>
      <Unknown index="36" dependencies=""/>
      <Unknown index="41" dependencies=""/>
      <Unknown index="43" dependencies=""/>
      <Unknown index="47" dependencies=""/>
      <Unknown index="48" dependencies=""/>
      <Unknown index="49" dependencies=""/>
      <Unknown index="50" dependencies=""/>
      <Unknown index="51" dependencies=""/>
      <Unknown index="52" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="21" dependencies="21"/>
      <Unknown index="22" dependencies="22"/>
      <Unknown index="23" dependencies="1 2 3 19 20 21 22 33"/>
      <Unknown index="24" dependencies="1 2 3 19 20 21 22 33"/>
      <Unknown index="44" dependencies="1 19"/>
      <Unknown index="45" dependencies="1 2 3 19 20 21 22 33"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="19" dependencies=""/>
      <Unknown index="20" dependencies=""/>
      <Unknown index="21" dependencies=""/>
      <Unknown index="22" dependencies=""/>
      <Unknown index="23" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 14 15 16 17 18 42"/>
      <Unknown index="24" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 14 15 16 17 18 42"/>
      <Unknown index="25" dependencies=""/>
      <Unknown index="26" dependencies=""/>
      <Unknown index="27" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 14 15 16 17 18 42"/>
      <Unknown index="28" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 14 15 16 17 18 42"/>
      <Unknown index="29" dependencies="1 6 8 9 10 11 12 15 16 17"/>
      <Unknown index="30" dependencies="1 8 9 10 11 12 15 16 17"/>
      <Unknown index="31" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 14 15 16 17 18 42"/>
      <Unknown index="32" dependencies=""/>
      <Unknown index="33" dependencies=""/>
      <Unknown index="34" dependencies="1 6 8 9 10 11 12 15 16 17"/>
      <Unknown index="35" dependencies=""/>
      <Unknown index="36" dependencies=""/>
      <Unknown index="41" dependencies=""/>
      <Unknown index="43" dependencies="18 42"/>
      <Unknown index="44" dependencies="1 6 8 9 10 11 12 15 16 17"/>
      <Unknown index="45" dependencies=""/>
      <Unknown index="47" dependencies=""/>
      <Unknown index="48" dependencies=""/>
      <Unknown index="49" dependencies=""/>
      <Unknown index="50" dependencies=""/>
      <Unknown index="51" dependencies=""/>
      <Unknown index="52" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
