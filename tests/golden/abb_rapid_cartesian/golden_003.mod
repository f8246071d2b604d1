MODULE golden_003
    ! cartesian
    ! ofpcomp: robtargets = TCP in the work object (mm, quaternion q1 = w first); confdata cf1,cf4,cf6 = quadrants of axes 1,4,6, cfx = arm configuration
    LOCAL CONST speeddata vofp1:=[25,500,5000,1000];
    LOCAL CONST robtarget p1:=[[1200.0000,40.0000,-500.0000],[0.00593119,0.86944241,-0.49392254,0.00867414],[-2,3,-5,0],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];
    PROC golden_003_path()
        ConfJ\On;
        ConfL\On;
        MoveL p1, vofp1, fine, golden_tool\WObj:=golden_wobj;
    ENDPROC
ENDMODULE
