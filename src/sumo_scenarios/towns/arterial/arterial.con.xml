<!-- Left-turn pockets: the leftmost lane (2) of each widened approach turns left only. -->
<connections>
    <connection from="pe1_J1" to="J1_N1"  fromLane="2" toLane="0"/>
    <connection from="pe1_J1" to="J1_pe2" fromLane="1" toLane="1"/>
    <connection from="pe1_J1" to="J1_pe2" fromLane="0" toLane="0"/>
    <connection from="pe1_J1" to="J1_S1"  fromLane="0" toLane="0"/>
    <connection from="pe2_J2" to="J2_N2"  fromLane="2" toLane="0"/>
    <connection from="pe2_J2" to="J2_pe3" fromLane="1" toLane="1"/>
    <connection from="pe2_J2" to="J2_pe3" fromLane="0" toLane="0"/>
    <connection from="pe2_J2" to="J2_S2"  fromLane="0" toLane="0"/>
    <connection from="pe3_J3" to="J3_N3"  fromLane="2" toLane="0"/>
    <connection from="pe3_J3" to="J3_E"   fromLane="1" toLane="1"/>
    <connection from="pe3_J3" to="J3_E"   fromLane="0" toLane="0"/>
    <connection from="pe3_J3" to="J3_S3"  fromLane="0" toLane="0"/>
    <connection from="pw3_J3" to="J3_S3"  fromLane="2" toLane="0"/>
    <connection from="pw3_J3" to="J3_pw2" fromLane="1" toLane="1"/>
    <connection from="pw3_J3" to="J3_pw2" fromLane="0" toLane="0"/>
    <connection from="pw3_J3" to="J3_N3"  fromLane="0" toLane="0"/>
    <connection from="pw2_J2" to="J2_S2"  fromLane="2" toLane="0"/>
    <connection from="pw2_J2" to="J2_pw1" fromLane="1" toLane="1"/>
    <connection from="pw2_J2" to="J2_pw1" fromLane="0" toLane="0"/>
    <connection from="pw2_J2" to="J2_N2"  fromLane="0" toLane="0"/>
    <connection from="pw1_J1" to="J1_S1"  fromLane="2" toLane="0"/>
    <connection from="pw1_J1" to="J1_W"   fromLane="1" toLane="1"/>
    <connection from="pw1_J1" to="J1_W"   fromLane="0" toLane="0"/>
    <connection from="pw1_J1" to="J1_N1"  fromLane="0" toLane="0"/>
</connections>
