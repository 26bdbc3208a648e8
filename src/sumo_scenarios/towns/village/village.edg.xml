<edges>
    <edge id="V0_T1" from="V0" to="T1" numLanes="1" priority="3"/>
    <edge id="T1_V0" from="T1" to="V0" numLanes="1" priority="3"/>
    <edge id="T1_T2" from="T1" to="T2" numLanes="1" priority="3"/>
    <edge id="T2_T1" from="T2" to="T1" numLanes="1" priority="3"/>
    <!-- the bridge: one long edge, two lanes each way, gently arched in plan -->
    <edge id="T2_V3" from="T2" to="V3" numLanes="2" priority="3" speed="16.67" shape="200,0 400,25 700,25 900,0"/>
    <edge id="V3_T2" from="V3" to="T2" numLanes="2" priority="3" speed="16.67" shape="900,0 700,25 400,25 200,0"/>
    <edge id="TS1_T1" from="TS1" to="T1" numLanes="1" priority="1"/>
    <edge id="T1_TS1" from="T1" to="TS1" numLanes="1" priority="1"/>
    <edge id="TN2_T2" from="TN2" to="T2" numLanes="1" priority="1"/>
    <edge id="T2_TN2" from="T2" to="TN2" numLanes="1" priority="1"/>
</edges>
