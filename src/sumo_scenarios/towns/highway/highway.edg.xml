<edges>
    <edge id="A_B" from="A" to="B" numLanes="3" speed="27.78"/>
    <edge id="B_C" from="B" to="C" numLanes="3" speed="27.78"/>
    <edge id="C_D" from="C" to="D" numLanes="3" speed="27.78"/>
    <edge id="D_A" from="D" to="A" numLanes="3" speed="27.78"/>
    <!-- off-ramp, service road with the rest area, on-ramp -->
    <edge id="B_R1"  from="B"  to="R1" numLanes="1" speed="16.67" shape="500,0 570,-20 630,-80 650,-110"/>
    <edge id="R1_R2" from="R1" to="R2" numLanes="2" speed="13.89"/>
    <edge id="R2_C"  from="R2" to="C"  numLanes="1" speed="22.22" shape="1050,-110 1070,-80 1130,-20 1200,0"/>
</edges>
