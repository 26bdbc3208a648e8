<edges>
    <!-- eastbound main line -->
    <edge id="W_pe1"   from="W"   to="pe1" numLanes="2"/>
    <edge id="pe1_J1"  from="pe1" to="J1"  numLanes="3"/>
    <edge id="J1_pe2"  from="J1"  to="pe2" numLanes="2"/>
    <edge id="pe2_J2"  from="pe2" to="J2"  numLanes="3"/>
    <edge id="J2_pe3"  from="J2"  to="pe3" numLanes="2"/>
    <edge id="pe3_J3"  from="pe3" to="J3"  numLanes="3"/>
    <edge id="J3_E"    from="J3"  to="E"   numLanes="2"/>
    <!-- westbound main line -->
    <edge id="E_pw3"   from="E"   to="pw3" numLanes="2"/>
    <edge id="pw3_J3"  from="pw3" to="J3"  numLanes="3"/>
    <edge id="J3_pw2"  from="J3"  to="pw2" numLanes="2"/>
    <edge id="pw2_J2"  from="pw2" to="J2"  numLanes="3"/>
    <edge id="J2_pw1"  from="J2"  to="pw1" numLanes="2"/>
    <edge id="pw1_J1"  from="pw1" to="J1"  numLanes="3"/>
    <edge id="J1_W"    from="J1"  to="W"   numLanes="2"/>
    <!-- side streets, one lane each way -->
    <edge id="N1_J1" from="N1" to="J1" numLanes="1" speed="13.89"/>
    <edge id="J1_N1" from="J1" to="N1" numLanes="1" speed="13.89"/>
    <edge id="S1_J1" from="S1" to="J1" numLanes="1" speed="13.89"/>
    <edge id="J1_S1" from="J1" to="S1" numLanes="1" speed="13.89"/>
    <edge id="N2_J2" from="N2" to="J2" numLanes="1" speed="13.89"/>
    <edge id="J2_N2" from="J2" to="N2" numLanes="1" speed="13.89"/>
    <edge id="S2_J2" from="S2" to="J2" numLanes="1" speed="13.89"/>
    <edge id="J2_S2" from="J2" to="S2" numLanes="1" speed="13.89"/>
    <edge id="N3_J3" from="N3" to="J3" numLanes="1" speed="13.89"/>
    <edge id="J3_N3" from="J3" to="N3" numLanes="1" speed="13.89"/>
    <edge id="S3_J3" from="S3" to="J3" numLanes="1" speed="13.89"/>
    <edge id="J3_S3" from="J3" to="S3" numLanes="1" speed="13.89"/>
</edges>
