<edges>
    <!-- row 0, eastbound -->
    <edge id="W0_J00" from="W0" to="J00" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J00_J10" from="J00" to="J10" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J10_J20" from="J10" to="J20" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J20_E0" from="J20" to="E0" numLanes="2" sidewalkWidth="2.5"/>
    <!-- row 1, westbound -->
    <edge id="E1_J21" from="E1" to="J21" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J21_J11" from="J21" to="J11" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J11_J01" from="J11" to="J01" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J01_W1" from="J01" to="W1" numLanes="2" sidewalkWidth="2.5"/>
    <!-- row 2, eastbound -->
    <edge id="W2_J02" from="W2" to="J02" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J02_J12" from="J02" to="J12" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J12_J22" from="J12" to="J22" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J22_E2" from="J22" to="E2" numLanes="2" sidewalkWidth="2.5"/>
    <!-- column 0, northbound -->
    <edge id="S0_J00" from="S0" to="J00" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J00_J01" from="J00" to="J01" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J01_J02" from="J01" to="J02" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J02_N0" from="J02" to="N0" numLanes="2" sidewalkWidth="2.5"/>
    <!-- column 1, southbound -->
    <edge id="N1_J12" from="N1" to="J12" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J12_J11" from="J12" to="J11" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J11_J10" from="J11" to="J10" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J10_S1" from="J10" to="S1" numLanes="2" sidewalkWidth="2.5"/>
    <!-- column 2, northbound -->
    <edge id="S2_J20" from="S2" to="J20" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J20_J21" from="J20" to="J21" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J21_J22" from="J21" to="J22" numLanes="2" sidewalkWidth="2.5"/>
    <edge id="J22_N2" from="J22" to="N2" numLanes="2" sidewalkWidth="2.5"/>
</edges>
