within SoftGrasp.Examples;
model CompressCube "Compress the 40 mm cube to 60 % nominal strain between frictionless platens"
  SoftGrasp.CompressionTestCube test(cWave = 40) "The specimen (Yeoh law; the paper's E and nu by default; a 10x faster numerical wave than its default, so the ramp's damping drag is small)";
  parameter SoftGrasp.Units.Length h = 0.04 "Height of the specimen (it is meshed at 40 mm)";
  parameter Real maxStrain(unit = "1") = 0.6 "Largest nominal strain";
  parameter SoftGrasp.Units.Time tRamp = 3 "Ramp time";
  output SoftGrasp.Units.Force force = test.force "Platen force, positive in compression";
  output SoftGrasp.Units.Pressure stress = test.stress "Nominal stress";
  output Real strain(unit = "1") = test.strain "Nominal strain";
  output Real lateralStrain(unit = "1") = test.lateralStrain "Lateral strain at mid-height";
equation
  test.dRef = maxStrain*h*min(1, max(0, time/tRamp));
  annotation(experiment(StartTime = 0, StopTime = 3.5, Interval = 0.001), Documentation(info = "<html>
<p>A slow ramp of the upper platen to 60 % nominal strain in 3 s, then a hold; the nominal stress
over the strain is the specimen's compression curve (at small strain, slope E; the lateral strain
over the axial strain is -nu). Frictionless platens compress the mesh homogeneously, so the curve is
the law's uniaxial response (<code>orchestrator.model.material</code>, <code>Law.uniaxial</code>).
<code>softgrasp identify</code> fits the law to measured curves. The specimen's inertia and damping are
numerical (node density E/cWave<sup>2</sup>, damping ratio zeta on the first axial mode): the ramp adds a
drag of about E &pi; zeta v/(2 cWave) to the stress (1.5 kPa here, under 1 % beyond 5 % strain).</p>
</html>"));
end CompressCube;
