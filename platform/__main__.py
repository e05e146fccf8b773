from fcg.cli import main

main()
