<additional>
    <busStop id="bs_rest_w" name="Rest Area West" lane="R1_R2_0" startPos="60" endPos="90"/>
    <busStop id="bs_rest_e" name="Rest Area East" lane="R1_R2_0" startPos="330" endPos="360"/>
    <parkingArea id="pa_rest_1" lane="R1_R2_0" startPos="110" endPos="170" roadsideCapacity="6"/>
    <parkingArea id="pa_rest_2" lane="R1_R2_0" startPos="250" endPos="310" roadsideCapacity="6"/>
    <poi id="gas_rest" type="gas_station" lane="R1_R2_0" pos="205" posLat="-16"/>
    <poi id="food_rest" type="food_stall" lane="R1_R2_1" pos="140" posLat="10"/>
    <poi id="cafe_rest" type="cafe" lane="R1_R2_1" pos="290" posLat="10"/>
    <poi id="gas_hwy" type="gas_station" lane="D_A_0" pos="900" posLat="-20"/>
</additional>
